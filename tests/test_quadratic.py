import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gtamp_jax import VOO, Box, maximize
from gtamp_jax.quadratic import FULL_MAX_DIM, WINDOW_PER_NEIGHBOUR, num_coefficients, num_neighbours, quadratic_step


def concave(centre: np.ndarray, curvature: np.ndarray):
    return lambda x: -jnp.sum(((x - centre) @ curvature) * (x - centre), -1)


def around(b: np.ndarray, count: int, radius: float, seed: int) -> np.ndarray:
    return b + radius * np.random.default_rng(seed).uniform(-1, 1, (count, b.size))


@pytest.mark.slow
@pytest.mark.parametrize("dim", [3, FULL_MAX_DIM + 2])
def test_step_of_an_exact_quadratic_reaches_its_maximum_inside_the_trust_region(dim):
    """Neighbours spread over a radius of ~6 around b, maximum 1 away: the step lands on it."""
    space = Box([-10.0] * dim, [10.0] * dim)
    rng = np.random.default_rng(0)
    b = np.zeros(dim)
    centre = rng.normal(size=dim) / np.sqrt(dim)
    if dim <= FULL_MAX_DIM:
        q = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
        curvature = q @ np.diag(np.linspace(1.0, 10.0, dim)) @ q.T  # rotated: needs the cross terms
    else:
        curvature = np.diag(np.linspace(1.0, 10.0, dim))  # separable model above FULL_MAX_DIM
    f = concave(centre, curvature)
    x = np.vstack([b, around(b, 4 * num_coefficients(dim), 10.0, 1)])
    y = np.asarray(f(jnp.asarray(x)))
    step = quadratic_step(
        space,
        jnp.asarray(x, jnp.float32),
        jnp.asarray(y, jnp.float32),
        jnp.asarray(len(x)),
        jnp.asarray(b, jnp.float32),
        jnp.asarray(y[0], jnp.float32),
    )
    np.testing.assert_allclose(np.asarray(step), centre, atol=1e-2)


@pytest.mark.slow
def test_step_is_shortened_to_the_neighbours_spread():
    space = Box([-100.0] * 2, [100.0] * 2)
    f = concave(np.array([50.0, 0.0]), np.eye(2))
    x = np.vstack([np.zeros(2), around(np.zeros(2), 40, 1.0, 2)])
    y = np.asarray(f(jnp.asarray(x)))
    k = num_neighbours(2, len(x))
    newest = x[-WINDOW_PER_NEIGHBOUR * k :]  # b, at index 0, is not among them: its step is from b all the same
    spread = np.sqrt(np.mean(np.sort(np.sum(newest**2, 1))[:k]))
    step = np.asarray(
        quadratic_step(
            space,
            jnp.asarray(x, jnp.float32),
            jnp.asarray(y, jnp.float32),
            jnp.asarray(len(x)),
            jnp.zeros(2),
            jnp.asarray(y[0], jnp.float32),
        )
    )
    assert np.linalg.norm(step) == pytest.approx(spread, rel=1e-3)
    assert step[0] > 0.99 * np.linalg.norm(step)


def test_too_few_finite_values_give_no_step():
    space = Box([-1.0] * 3, [1.0] * 3)
    need = 2 * num_coefficients(3)
    x = jnp.asarray(around(np.zeros(3), 2 * need, 1.0, 3), jnp.float32)
    y = -jnp.sum(x**2, -1)
    few = quadratic_step(space, x, y, jnp.asarray(need - 1), x[0], y[0])
    y_bad = y.at[: need + 1].set(-jnp.inf)
    infinite = quadratic_step(space, x, y_bad, jnp.asarray(need + 2), x[0], y[0])
    assert not np.any(np.asarray(few)) and not np.any(np.asarray(infinite))
    assert np.any(np.asarray(quadratic_step(space, x, y, jnp.asarray(2 * need), x[0], y[0])))


def test_the_model_climbs_a_narrow_rotated_valley_faster():
    """A 1000:1 valley at 45°: isotropic cell samples stall, the model's steps follow it (to 1e-5 or
    closer: the float32 fits round by the CPU's vector width, and one seed ends at 9e-6 on AVX-512)."""
    space = Box([-50.0] * 2, [50.0] * 2)
    r = np.array([[1.0, 1.0], [-1.0, 1.0]]) / np.sqrt(2)
    f = concave(np.array([30.0, 30.0]), r @ np.diag([0.001, 1.0]) @ r.T)
    with_model = [maximize(f, space, 300, seed=s).best_y for s in range(3)]
    without = [maximize(f, space, 300, seed=s, quadratic=0.0).best_y for s in range(3)]
    assert min(with_model) > -1e-4
    assert max(without) < -1e-2


def test_model_proposals_stay_in_the_best_cell():
    space = Box([-5.0] * 2, [5.0] * 2)
    opt = VOO(space, omega=0.0, quadratic=1.0, capacity=64)
    x = jnp.asarray(around(np.zeros(2), 60, 4.0, 4), jnp.float32)
    y = -jnp.sum((x - 3.0) ** 2, -1)
    state = opt.tell(opt.init(), x, y)
    proposals = np.asarray(opt.ask(jax.random.key(0), state, 64)[0])
    sq = np.sum((proposals[:, None] - np.asarray(x)[None]) ** 2, -1)
    assert np.all(np.argmin(sq, 1) == int(np.argmax(np.asarray(y))))
    assert len(np.unique(proposals, axis=0)) == 64


@pytest.mark.parametrize("value", [-0.1, 1.5, float("nan")])
def test_quadratic_outside_zero_one_is_an_error(value):
    with pytest.raises(ValueError, match="quadratic must be a probability"):
        VOO(Box([0.0], [1.0]), quadratic=value)
