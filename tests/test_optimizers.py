import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gtamp_jax import Box, maximize, optimizers

SPACE = Box([-1.0] * 3, [1.0] * 3)
CENTRE = jnp.array([0.37, -0.55, 0.21])


def smooth(x):
    return -jnp.sum((x - CENTRE) ** 2, -1)


def mean_best(method: str, budget: int, seeds=range(4), **options) -> float:
    return float(np.mean([maximize(smooth, SPACE, budget, method=method, seed=s, **options).best_y for s in seeds]))


@pytest.mark.slow
@pytest.mark.parametrize("method", ["voo", "doo", "soo", "gpucb", "cmaes"])
def test_each_method_beats_uniform_on_a_smooth_function(method):
    budget = 80
    assert mean_best(method, budget) > mean_best("uniform", budget) + 0.01


@pytest.mark.parametrize("method", ["doo", "soo"])
@pytest.mark.parametrize("batch", [1, 3, 8])
def test_partition_methods_evaluate_distinct_cell_centres(method, batch):
    res = maximize(smooth, SPACE, 40, method=method, batch=batch)
    assert len(np.unique(res.points, axis=0)) == 40
    assert np.all(res.points >= SPACE.lo) and np.all(res.points <= SPACE.hi)


def test_soo_batch_of_one_is_the_sequential_sweep():
    """The first evaluations of SOO on a known function: root, its halves, then the better half's."""
    space = Box([0.0, 0.0], [4.0, 2.0])
    res = maximize(lambda x: -jnp.abs(x[:, 0] - 3.5), space, 5, method="soo")
    np.testing.assert_allclose(res.points, [[2, 1], [1, 1], [3, 1], [2.5, 1], [3.5, 1]])


def test_cmaes_cuts_asks_from_whole_generations():
    opt = optimizers.make("cmaes", SPACE, 100)
    state = opt.init(jax.random.key(0))
    for n in (4, 4, 4, 4, 3):
        x, state = opt.ask(None, state, n)
        assert x.shape == (n, 3)
        state = opt.tell(state, x, np.asarray(smooth(jnp.asarray(x))))
    assert state.es.popsize == 8 and state.generations_told == 2
    fixed = optimizers.make("cmaes", SPACE, 100, popsize=6)
    state = fixed.init(jax.random.key(0))
    x, state = fixed.ask(None, state, 4)
    state = fixed.tell(state, x, np.zeros(4))
    with pytest.raises(ValueError, match="crosses a generation of 6"):
        fixed.ask(None, state, 4)


def test_cmaes_survives_nonfinite_values():
    res = maximize(lambda x: np.where(x[:, 0] > 0, np.nan, -np.sum(x**2, 1)), SPACE, 60, method="cmaes")
    assert np.isfinite(res.best_y) and res.num_nonfinite > 0


def test_unknown_method_and_option():
    with pytest.raises(ValueError, match="unknown 'nelder-mead'"):
        maximize(smooth, SPACE, 10, method="nelder-mead")
    with pytest.raises(ValueError, match="unknown option 'omega'"):
        maximize(smooth, SPACE, 10, method="soo", omega=0.5)
