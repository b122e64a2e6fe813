import math

import jax.numpy as jnp
import numpy as np
import pytest

from gtamp_jax import Box


@pytest.mark.parametrize(
    "lo, hi, match",
    [
        ([0.0, 1.0], [1.0, 1.0], "dimension 1 has lo=1.0 >= hi=1.0"),
        ([0.0, np.nan], [1.0, 1.0], "finite"),
        ([0.0], [1.0, 2.0], "equal length"),
        ([[0.0]], [[1.0]], "1-D"),
        ([], [], "at least one dimension"),
    ],
)
def test_bad_bounds_name_the_problem(lo, hi, match):
    with pytest.raises(ValueError, match=match):
        Box(lo, hi)


def test_bad_weights_and_angles():
    with pytest.raises(ValueError, match="weights"):
        Box([0, 0], [1, 1], weights=[1.0, -1.0])
    with pytest.raises(ValueError, match="angle_dims entry 3"):
        Box([0, 0], [1, 1], angle_dims=(3,))
    with pytest.raises(ValueError, match="spans more than 2π"):
        Box([0, -4], [1, 4], angle_dims=(1,))


def test_se2_distance_wraps_the_angle():
    box = Box.se2([0, 0], [1, 1], angle_weight=2.0)
    a = jnp.array([0.0, 0.0, math.pi - 0.1])
    b = jnp.array([0.0, 0.0, -math.pi + 0.1])
    assert float(box.sq_distance(a, b)) == pytest.approx(2.0 * 0.2**2, rel=1e-4)
    assert box.diameter == pytest.approx(math.sqrt(1 + 1 + 2 * math.pi**2))


def test_pairwise_matches_direct_distance(key):
    box = Box([-3, -1, 0], [3, 1, 5], weights=[1.0, 4.0, 0.5])
    x, p = box.sample(key, 7), box.sample(jnp.ones(2, jnp.uint32), 5)
    direct = box.sq_distance(x[:, None], p[None])
    np.testing.assert_allclose(box.pairwise_sq_distance(x, p), direct, rtol=1e-4, atol=1e-4)


def test_boxes_are_equal_by_bounds_weights_and_angles():
    a = Box.se2([0, 0], [4, 4], angle_weight=3.0)
    assert a == Box.se2([0.0, 0.0], [4.0, 4.0], angle_weight=3.0) and hash(a) == hash(Box.se2([0, 0], [4, 4], 3.0))
    assert a != Box.se2([0, 0], [4, 4], angle_weight=2.0)
    assert a != Box([0, 0, -math.pi], [4, 4, math.pi], weights=[1, 1, 3])  # same numbers, no wrap-around
    assert Box([0, 0], [1, 1]) != Box([0, 0], [1, 2]) and Box([0], [1]) != "Box([0], [1])"
