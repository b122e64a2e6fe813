"""The tracking domain's trap: its Q* is the return of the best continuation, and it ranks siblings differently."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.tracking import Tracking, best_outside
from gtamp_jax import objectives
from gtamp_jax.problem import check


def _walk(problem: Tracking, offsets: list[np.ndarray]) -> tuple[float, list[float]]:
    """The return of taking κ = κ*(s) + offset at each depth, and Q*(s, κ) at each step."""
    box, state, total, qs = problem.space(0), problem.init_state(), 0.0, []
    for depth, offset in enumerate(offsets):
        kappa = box.lo + problem.optimum_unit(state.last) * (box.hi - box.lo) + offset
        batch = jax.tree.map(lambda a: np.asarray(a)[None], state)
        qs.append(float(problem.q_star(batch, np.array([depth]), np.asarray(kappa)[None])[0]))
        t = problem.step(state, jnp.int32(depth), jnp.asarray(kappa, jnp.float32))
        total, state = total + float(t.reward), t.state
        if not bool(t.feasible):
            break
    return total, qs


@pytest.mark.slow
def test_the_best_outside_the_trap_is_an_upper_bound_of_dense_samples():
    r = best_outside("griewank", 3, 20.0)
    assert r <= -(20.0**2) / 4000  # f ≤ −‖x‖²/4000 everywhere
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200_000, 3))
    x *= rng.uniform(20.0, 25.0, (len(x), 1)) / np.linalg.norm(x, axis=1, keepdims=True)
    sampled = np.asarray(objectives.griewank(jnp.asarray(x, jnp.float32)))
    assert sampled.max() <= r + 1e-6 and sampled.max() > r - 0.01  # found, and nothing beats it


@pytest.mark.slow
def test_a_trapped_step_dooms_the_last_and_q_star_is_each_walks_return():
    problem = Tracking("griewank", 3, 3, trap=150.0, threshold=-50.0, instance=3)
    check(problem)
    assert problem.features(jax.tree.map(lambda a: np.asarray(a)[None], problem.init_state())).shape == (1, 4)
    rng = np.random.default_rng(1)
    outside = rng.normal(size=3)
    outside *= 160.0 / np.linalg.norm(outside)
    sound, q_sound = _walk(problem, [outside, outside, np.zeros(3)])
    doomed, q_doomed = _walk(problem, [np.zeros(3), np.zeros(3), np.zeros(3)])
    assert doomed < sound  # the best rewards of the first step lose the plan's last step
    assert doomed == pytest.approx(2 * problem.best_reward - 2.0, abs=1e-3)  # two peaks, then a dead end
    best = problem.horizon * problem.best_reward
    assert problem.optimal_return < best and problem.optimal_return > sound - 1e-3
    # Q* of the first κ is the return of the best way on from it: a sibling with less reward ranks higher.
    assert q_doomed[0] == pytest.approx(doomed, abs=1e-3)
    assert q_sound[0] > q_doomed[0] and q_sound[0] >= sound - 1e-3
    assert q_sound[-1] == pytest.approx(problem.best_reward, abs=1e-3)  # the last step is its reward


def test_without_a_trap_q_star_and_the_optimum_are_the_closed_form():
    problem = Tracking("griewank", 3, 4)
    assert problem.optimal_return == pytest.approx(4 * problem.best_reward)
    total, qs = _walk(problem, [np.zeros(3)] * 4)
    assert total == pytest.approx(problem.optimal_return, abs=1e-3)
    np.testing.assert_allclose(qs, [problem.best_reward * (4 - t) for t in range(4)], atol=1e-3)


def test_bad_traps():
    with pytest.raises(ValueError, match="trap must be a distance >= 0"):
        Tracking(trap=-1.0)
    with pytest.raises(ValueError, match="needs dim = 3"):
        Tracking(dim=10, trap=1.0)
    with pytest.raises(ValueError, match="no feasible κ outside it"):
        Tracking(trap=150.0)  # f ≥ −2 holds only within about 90 of κ*
