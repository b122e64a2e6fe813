"""The step of a local quadratic model around VOO's best point: a direction for its cell sample.

A Voronoi cell sample is isotropic around the best point, so in a narrow curved valley (Rosenbrock)
or on a wide bowl sampled with few evaluations (Griewank in 20-D) it improves slowly. The points
already evaluated near the best point say where it improves: a least-squares quadratic fitted to its
nearest neighbours, maximised inside a trust region the size of their spread, gives a step (the
trust-region step of derivative-free optimisers such as NEWUOA). VOO then draws along that step,
shrinking it until the point lies in the best cell, so every proposal stays a VOO proposal.

The full model has `1 + d + d(d+1)/2` coefficients; past `FULL_MAX_DIM` dimensions fitting it would
take most of a typical budget (462 points in 20-D), so the model drops the cross terms (separable,
`1 + 2d` coefficients).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.spaces import Box

__all__ = ["FULL_MAX_DIM", "num_coefficients", "num_neighbours", "quadratic_step"]

FULL_MAX_DIM = 10
NEIGHBOURS_PER_COEFFICIENT = 2  # least squares with twice as many points as unknowns
WINDOW_PER_NEIGHBOUR = 2  # neighbours are sought among the newest points, where the search has been
DAMPINGS = 8  # trust-region multipliers tried, log-spaced


def num_coefficients(dim: int) -> int:
    """Unknowns of the model in `dim` dimensions: full below `FULL_MAX_DIM`, separable above."""
    return 1 + 2 * dim + (dim * (dim - 1) // 2 if dim <= FULL_MAX_DIM else 0)


def _pairs(d: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) of the model's second-order terms: i ≤ j, only i = j when separable."""
    return np.triu_indices(d) if d <= FULL_MAX_DIM else (np.arange(d), np.arange(d))


def _features(z: jax.Array) -> jax.Array:
    """`[m, d] -> [m, P]`: 1, z, and the products z_i z_j over `_pairs`."""
    i, j = _pairs(z.shape[-1])
    return jnp.concatenate([jnp.ones_like(z[:, :1]), z, z[:, i] * z[:, j]], axis=1)


def _hessian(coef: jax.Array, d: int) -> jax.Array:
    i, j = _pairs(d)
    upper = jnp.zeros((d, d), coef.dtype).at[i, j].set(coef)
    return upper + upper.T  # 2·c_ii on the diagonal, c_ij off it


def num_neighbours(dim: int, capacity: int) -> int:
    """Points the model is fitted to; fewer told points than this and there is no step."""
    return min(NEIGHBOURS_PER_COEFFICIENT * num_coefficients(dim), capacity)


def quadratic_step(
    space: Box, points: jax.Array, values: jax.Array, count: jax.Array, b: jax.Array, value_b: jax.Array
) -> jax.Array:
    """The model's step `[d]` from `b` (in `space.difference` units), or zeros where the archive
    `points [C, d]` (first `count` told) holds too few finite values near `b` to fit it."""
    capacity, d = points.shape
    k = num_neighbours(d, capacity)
    window = min(WINDOW_PER_NEIGHBOUR * k, capacity)
    start = jnp.clip(count - window, 0, capacity - window)
    near_points = jax.lax.dynamic_slice_in_dim(points, start, window)
    near_values = jax.lax.dynamic_slice_in_dim(values, start, window)
    told = start + jnp.arange(window) < count
    usable = told & jnp.isfinite(near_values)
    root_w = jnp.sqrt(jnp.asarray(space.weights, points.dtype))
    rel = jnp.where(usable[:, None], space.difference(near_points, b) * root_w, 0.0)
    sq = jnp.where(usable, jnp.sum(rel**2, -1), jnp.inf)
    _, nearest = jax.lax.top_k(-sq, k)
    ok = usable[nearest]
    spread = jnp.sqrt(jnp.sum(jnp.where(ok, sq[nearest], 0.0)) / jnp.maximum(jnp.sum(ok), 1))
    z = rel[nearest] / jnp.maximum(spread, 1e-30)
    y = jnp.where(ok, near_values[nearest] - value_b, 0.0)
    y = y / jnp.maximum(jnp.sqrt(jnp.mean(y**2)), 1e-30)
    a = jnp.where(ok[:, None], _features(z), 0.0)
    p = a.shape[1]
    normal = jax.scipy.linalg.cho_factor(a.T @ a + 1e-6 * jnp.eye(p, dtype=a.dtype))
    coef = jax.scipy.linalg.cho_solve(normal, a.T @ y)
    g, h = coef[1 : 1 + d], _hessian(coef[1 + d :], d)
    if d <= FULL_MAX_DIM:
        curvature, basis = jnp.linalg.eigh(h)
    else:
        curvature, basis = jnp.diagonal(h), jnp.eye(d, dtype=h.dtype)
    g_basis = basis.T @ g
    scale = jnp.max(jnp.abs(curvature)) + jnp.linalg.norm(g) + 1e-12
    mu = jnp.max(jnp.maximum(curvature, 0.0)) + jnp.logspace(-3, 3, DAMPINGS, dtype=a.dtype) * scale
    steps = -(g_basis[None, :] / (curvature[None, :] - mu[:, None])) @ basis.T  # [DAMPINGS, d]
    steps = steps / jnp.maximum(jnp.linalg.norm(steps, axis=1, keepdims=True), 1.0)  # inside radius 1
    gain = steps @ g + 0.5 * jnp.sum((steps @ h) * steps, axis=1)
    step = steps[jnp.argmax(gain)] * spread / root_w
    fitted = (jnp.sum(ok) >= k) & jnp.all(jnp.isfinite(step)) & (jnp.max(gain) > 0)
    return jnp.where(fitted, step, 0.0)
