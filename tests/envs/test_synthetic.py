import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.synthetic import Synthetic
from gtamp_jax.problem import Problem


def test_is_a_problem_and_scores_as_the_reference():
    p = Synthetic("griewank", 3, horizon=2)
    assert isinstance(p, Problem)
    s0 = p.init_state()
    good = p.step(s0, jnp.int32(0), jnp.zeros(3))
    assert bool(good.feasible) and float(good.reward) == pytest.approx(100.0, abs=1e-4)
    assert int(good.state.depth) == 1 and not bool(good.goal)
    bad = p.step(s0, jnp.int32(0), jnp.full(3, 500.0))
    value = float(bad.reward) + 2.0
    assert not bool(bad.feasible) and value < p.threshold and int(bad.state.depth) == 0
    done = p.step(good.state, jnp.int32(1), jnp.zeros(3))
    assert bool(done.goal)


def test_step_vmaps_over_a_batch_of_leaves():
    p = Synthetic("rastrigin", 10)
    kappa = p.space(0).sample(jax.random.key(0), 64).at[0].set(0.0)
    states = jax.vmap(lambda _: p.init_state())(jnp.arange(64))
    out = jax.jit(jax.vmap(p.step))(states, jnp.zeros(64, jnp.int32), kappa)
    assert out.reward.shape == (64,) and bool(out.feasible[0])
    np.testing.assert_array_equal(out.state.depth, out.feasible.astype(np.int32))


def test_bad_settings():
    with pytest.raises(ValueError, match="no threshold for ackley-3"):
        Synthetic("ackley", 3)
    with pytest.raises(ValueError, match="horizon must be"):
        Synthetic("griewank", 3, horizon=0)
    with pytest.raises(ValueError, match="discount must be"):
        Synthetic("griewank", 3, discount=-0.5)
