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
    best = jnp.asarray(p.optimum_offset)
    good = p.step(s0, jnp.int32(0), best)
    assert bool(good.feasible) and float(good.reward) == pytest.approx(100.0, abs=1e-4)
    assert int(good.state.depth) == 1 and not bool(good.goal)
    bad = p.step(s0, jnp.int32(0), jnp.full(3, 500.0))
    value = float(bad.reward) + 2.0
    assert not bool(bad.feasible) and value < p.threshold and int(bad.state.depth) == 0
    done = p.step(good.state, jnp.int32(1), best)
    assert bool(done.goal)


def test_the_shift_moves_the_optimum_off_the_centre_and_keeps_values():
    p, plain = Synthetic("rastrigin", 10), Synthetic("rastrigin", 10, shift=0.0)
    offset = p.optimum_offset
    half = (p.space(0).hi - p.space(0).lo) / 2
    assert np.all(np.abs(offset) <= 0.25 * half) and np.linalg.norm(offset) > 0.1 * np.linalg.norm(half)
    s0, d0 = p.init_state(), jnp.int32(0)
    x = jnp.linspace(-1.0, 1.0, 10)
    assert float(p.step(s0, d0, x + offset).reward) == pytest.approx(float(plain.step(s0, d0, x).reward), rel=1e-5)
    assert float(p.step(s0, d0, jnp.zeros(10)).reward) < 100.0 - 1.0  # the centre is no longer the optimum


@pytest.mark.slow
def test_step_vmaps_over_a_batch_of_leaves():
    p = Synthetic("rastrigin", 10)
    kappa = p.space(0).sample(jax.random.key(0), 64).at[0].set(jnp.asarray(p.optimum_offset))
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
