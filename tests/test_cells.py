import jax
import numpy as np
import pytest

from gtamp_jax import Box
from gtamp_jax.cells import cell_radii, exact_radii, radii


@pytest.mark.slow
def test_exact_and_monte_carlo_radii_agree_in_two_dimensions():
    space = Box([0.0, 0.0], [2.0, 1.0])
    points = np.random.default_rng(0).uniform([0, 0], [2, 1], (20, 2)).astype(np.float32)
    exact = exact_radii(space, points)
    mc = np.asarray(cell_radii(jax.random.key(0), space, points, np.ones(20, bool), 200_000))
    assert np.all(mc <= exact + 1e-5)  # the estimate only sees points inside the cell
    np.testing.assert_allclose(mc, exact, rtol=0.05)


def test_a_lone_point_owns_the_box_and_radii_never_grow_as_cells_split():
    space = Box([0.0, 0.0, 0.0], [1.0, 2.0, 1.0])
    rng = np.random.default_rng(1)
    points = rng.uniform(space.lo, space.hi, (12, 3))
    corners = np.array(np.meshgrid(*zip(space.lo, space.hi, strict=True))).T.reshape(-1, 3)
    np.testing.assert_allclose(exact_radii(space, points[:1])[0], np.max(np.linalg.norm(corners - points[0], axis=1)))
    previous = exact_radii(space, points[:1])
    for n in range(2, 13):
        now = exact_radii(space, points[:n])
        assert np.all(now[: n - 1] <= previous + 1e-9)
        previous = now


def test_siblings_closer_than_qhull_can_split_share_a_cell():
    space = Box([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    shared = exact_radii(space, np.array([[0.3, 0.2, 0.4], [0.8, 0.8, 0.8]]))
    for gap in (1e-6, 1e-8, 1e-12, 0.0):  # qhull rejected the generator as an interior point below ~1e-9
        out = exact_radii(space, np.array([[0.3, 0.2, 0.4], [0.3 + gap, 0.2, 0.4], [0.8, 0.8, 0.8]]))
        assert np.all(np.isfinite(out)) and out[0] <= shared[0] + 1e-9
        assert np.isclose(out[2], shared[1])  # the far point's cell is the same whether one sibling or two
    for gap in (2e-8, 3e-9):  # the middle point's cell is a slab of that width: its radius is the face's half-diagonal
        out = exact_radii(space, np.array([[0.5, 0.5, 0.5], [0.5 - gap, 0.5, 0.5], [0.5 + gap, 0.5, 0.5]]))
        assert np.sqrt(0.5) - 1e-6 <= out[0] <= np.sqrt(0.5) + 1e-5


def test_weights_are_a_change_of_coordinates():
    weighted = Box([0.0, 0.0], [1.0, 1.0], weights=[4.0, 1.0])
    plain = Box([0.0, 0.0], [2.0, 1.0])
    points = np.random.default_rng(2).uniform(0, 1, (8, 2))
    np.testing.assert_allclose(exact_radii(weighted, points), exact_radii(plain, points * [2.0, 1.0]), rtol=1e-9)


@pytest.mark.slow
def test_radii_picks_exact_in_few_dimensions_and_floors_the_estimate_elsewhere():
    low = Box([0.0] * 2, [1.0] * 2)
    points = np.random.default_rng(3).uniform(0, 1, (6, 2)).astype(np.float32)
    np.testing.assert_allclose(radii(jax.random.key(0), low, points), exact_radii(low, points), rtol=1e-6)
    high = Box([0.0] * 8, [1.0] * 8)
    points = np.random.default_rng(4).uniform(0, 1, (40, 8)).astype(np.float32)
    r = radii(jax.random.key(0), high, points, mc_samples=16)  # too few samples to reach every cell
    gap = np.sqrt(
        np.min(np.where(np.eye(40, dtype=bool), np.inf, np.sum((points[:, None] - points[None]) ** 2, -1)), 1)
    )
    assert np.all(r >= gap / 2 - 1e-6) and np.all(r <= np.sqrt(8))
    # where the exact radii are known (3-D), the Monte-Carlo estimate is an underestimate that the floor
    # lifts where no sample reached far, and that closes on the exact radius with more samples
    box = Box([0.0] * 3, [1.0] * 3)
    points = np.random.default_rng(5).uniform(0, 1, (12, 3)).astype(np.float32)
    exact = exact_radii(box, points)
    few, many = (radii(jax.random.key(1), box, points, exact_max_dim=0, mc_samples=m) for m in (8, 1 << 16))
    gap = np.sqrt(
        np.min(np.where(np.eye(12, dtype=bool), np.inf, np.sum((points[:, None] - points[None]) ** 2, -1)), 1)
    )
    assert np.all(few <= exact + 1e-5) and np.all(many <= exact + 1e-5)
    assert np.any(np.isclose(few, gap / 2, atol=1e-6)) and np.all(few >= gap / 2 - 1e-6)
    assert np.mean(exact - many) < 0.25 * np.mean(exact - few)
