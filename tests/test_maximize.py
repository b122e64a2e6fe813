import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gtamp_jax as g
from gtamp_jax import Box, maximize

SPACE = Box([-2.0] * 2, [2.0] * 2)


def f(x):
    return -jnp.sum(x**2, -1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"budget": 0}, "budget must be an integer >= 1"),
        ({"budget": 2.5}, "budget must be"),
        ({"batch": 0}, "batch must be"),
        ({"omega": 2.0}, "omega must be a probability"),
    ],
)
def test_bad_arguments_are_value_errors(kwargs, match):
    args = {"budget": 10, **kwargs}
    with pytest.raises(ValueError, match=match):
        maximize(f, SPACE, **args)


def test_space_must_be_a_box():
    with pytest.raises(ValueError, match="space must be a gtamp_jax.Box"):
        maximize(f, ([0.0], [1.0]), 10)


@pytest.mark.slow
@pytest.mark.parametrize("batch", [1, 4, 7])
def test_budget_is_spent_exactly_in_any_batch(batch):
    res = maximize(f, SPACE, 30, batch=batch)
    assert res.num_evaluations == 30 and res.points.shape == (30, 2) and res.history.shape == (30,)
    assert np.all(np.diff(res.history) >= 0)
    assert res.best_y == pytest.approx(float(f(jnp.asarray(res.best_x[None]))[0]), rel=1e-5)


@pytest.mark.slow
def test_python_objectives_run_on_the_host():
    calls = []

    def host(x):
        assert isinstance(x, np.ndarray)
        calls.append(len(x))
        return -np.sum(x**2, axis=1)

    res = maximize(host, SPACE, 50, batch=8, jax_objective=False)
    assert sum(calls) == 50 and res.best_y > -1.0 and res.compile_s == 0.0 and res.path == "host"


def test_jax_path_compiles_once_then_reuses_the_loop():
    first = maximize(f, SPACE, 64, seed=0)
    again = maximize(f, SPACE, 64, seed=1)
    assert first.compile_s > 0 and again.compile_s == 0


def test_wrong_objective_shape_is_reported():
    with pytest.raises(ValueError, match=r"f must return shape \[4\]"):
        maximize(lambda x: np.zeros((len(x), 2)), SPACE, 8, batch=4)
    with pytest.raises(ValueError, match="does not trace as a JAX function"):
        maximize(lambda x: np.zeros(len(x)) + float(np.sum(x)), SPACE, 8, jax_objective=True)


@pytest.mark.slow
def test_seeds_in_parallel_give_the_per_seed_numbers():
    obj = g.objectives.get("griewank", 3)
    together = g.maximize_seeds(obj.fn, obj.space, 120, [0, 1, 5], method="voo", batch=4, quadratic=0.0)
    for seed, res in zip([0, 1, 5], together, strict=True):
        alone = g.maximize(obj.fn, obj.space, 120, method="voo", seed=seed, batch=4, quadratic=0.0)
        np.testing.assert_allclose(res.history, alone.history, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(res.best_x, alone.best_x, rtol=1e-5, atol=1e-5)
    # the quadratic model's fit rounds differently batched and alone (float32, and by the CPU's vector
    # width), so paths may drift for a while: most of the curve and the end agree
    together = g.maximize_seeds(obj.fn, obj.space, 120, [0, 1, 5], method="voo", batch=4)
    for seed, res in zip([0, 1, 5], together, strict=True):
        alone = g.maximize(obj.fn, obj.space, 120, method="voo", seed=seed, batch=4)
        close = np.isclose(res.history, alone.history, rtol=1e-2, atol=1e-2)
        assert close.mean() >= 0.9 and close[-1], (seed, np.flatnonzero(~close))

    def on_host(x):
        return np.array([-float(np.sum(np.asarray(v) ** 2)) for v in x])  # does not trace

    host = g.maximize_seeds(on_host, obj.space, 30, [0, 1], method="voo")
    assert [r.best_y for r in host] == [g.maximize(on_host, obj.space, 30, method="voo", seed=s).best_y for s in (0, 1)]
    with pytest.raises(ValueError, match="seeds must hold at least one seed"):
        g.maximize_seeds(obj.fn, obj.space, 10, [])


def test_a_buggy_jax_objective_raises_instead_of_running_on_the_host():
    import jax.numpy as jnp

    def buggy(x):  # a JAX function with a shape bug: [n, 2] @ [3] does not multiply
        return jnp.dot(x, jnp.ones(3))

    with pytest.raises(ValueError, match="failed while traced as a JAX function .*TypeError"):
        maximize(buggy, SPACE, 8, batch=4)
    jitted = maximize(lambda x: -jnp.sum(x**2, -1), SPACE, 8, batch=4)
    host = maximize(lambda x: -np.sum(np.asarray(x) ** 2, -1), SPACE, 8, batch=4)
    assert jitted.path == "jit" and host.path == "host"


def test_a_host_objective_ranks_values_closer_than_float32_resolves():
    """At f ≈ −1000 float32 values are 6e-5 apart; told relative to the best so far they rank to the end."""
    c = np.linspace(-1.0, 1.0, 5)

    def f(x):
        return -(np.sum((x - c) ** 2, -1) + 1e3)

    res = maximize(f, Box([-5.0] * 5, [5.0] * 5), 500, seed=0, jax_objective=False, quadratic=0.0)
    assert res.path == "host" and np.sum((res.best_x - c) ** 2) < 1e-9
    assert res.best_y == f(res.best_x[None])[0] and res.values.dtype == np.float64  # the values as f returned them
    opt = g.VOO(Box([-5.0] * 5, [5.0] * 5))
    state = opt.tell(opt.init(), np.zeros((2, 5)), np.array([1.0, -np.inf]))
    assert np.asarray(opt.shift(state, 0.5).values[:2]).tolist() == [0.5, -np.inf]


def test_the_host_loop_is_voos_ask_and_tell_with_the_values_relative_to_the_best():
    """The host path fuses each tell with the next ask; written out with VOO's public calls it is the same."""
    space = Box([-2.0] * 3, [2.0] * 3)

    def f(x):
        return -np.sum((x - 0.5) ** 2, -1) - 10.0

    res = maximize(f, space, 40, seed=3, batch=2, jax_objective=False)
    opt = g.VOO(space, capacity=40)
    k_init, k_loop = jax.random.split(jax.random.key(3))
    state, origin, points = opt.init(k_init), None, []
    x, state = opt.ask(jax.random.fold_in(k_loop, 0), state, 2)
    for i in range(1, 20):
        points.append(np.asarray(x))
        y = f(np.asarray(x, np.float64))
        top = float(y.max())
        moved = 0.0 if origin is None else max(top - origin, 0.0)
        origin = top if origin is None else max(origin, top)
        state = opt.tell(opt.shift(state, moved), x, y - origin)
        x, state = opt.ask(jax.random.fold_in(k_loop, i), state, 2)
    points.append(np.asarray(x))
    np.testing.assert_allclose(res.points, np.concatenate(points), atol=1e-6)
