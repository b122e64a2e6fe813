import jax.numpy as jnp
import numpy as np
import pytest

from gtamp_jax import objectives


@pytest.mark.parametrize(
    "name, optimum",
    [("griewank", 0.0), ("rastrigin", 0.0), ("rosenbrock", 1.0), ("ackley", 0.0), ("schwefel", 420.9687)],
)
@pytest.mark.parametrize("dim", [3, 10, 20])
def test_known_maximum_is_zero_at_the_optimum(name, optimum, dim):
    obj = objectives.get(name, dim)
    x = jnp.full((1, dim), optimum)
    assert float(obj.fn(x)[0]) == pytest.approx(0.0, abs=1e-2 * dim)
    away = jnp.asarray(obj.space.sample(jnp.zeros(2, jnp.uint32), 64))
    assert np.all(np.asarray(obj.fn(away)) < 1e-3)


def test_bounds_follow_the_reference():
    assert objectives.get("griewank", 4).space.hi[0] == 600
    assert objectives.get("rastrigin", 4).space.hi[0] == 5.12
    assert objectives.get("rosenbrock", 4).space.lo[0] == -100
    assert objectives.get("ackley", 4).space.hi[0] == 30
    assert objectives.get("shekel", 4).space.hi[0] == 500


def test_shekel_instance_is_fixed_per_dimension_and_peaks_at_a_centre():
    a, _ = objectives.shekel_instance(5)
    b, _ = objectives.shekel_instance(5)
    np.testing.assert_array_equal(a, b)
    obj = objectives.get("shekel", 5)
    values = np.asarray(obj.fn(jnp.asarray(a, jnp.float32)))
    assert values.max() == pytest.approx(obj.maximum, rel=1e-5)


def test_unknown_objective_and_bad_dim():
    with pytest.raises(ValueError, match="unknown name 'sphere'"):
        objectives.get("sphere", 3)
    with pytest.raises(ValueError, match="dim must be an integer >= 1"):
        objectives.get("griewank", 0)


def test_an_objective_fetched_again_is_the_same_compiled_function():
    import gtamp_jax as g

    a, b = objectives.get("rastrigin", 5), objectives.get("rastrigin", 5)
    assert a is b and a.fn is b.fn
    first = g.maximize(a.fn, a.space, 40, method="uniform", seed=0, batch=8)
    again = g.maximize(objectives.get("rastrigin", 5).fn, a.space, 40, method="uniform", seed=1, batch=8)
    assert first.compile_s > 0 and again.compile_s == 0
