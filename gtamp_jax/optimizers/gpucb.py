"""GP-UCB (Srinivas et al. 2010): an exact Gaussian process with an RBF kernel, in JAX.

Points live in the unit cube; values are standardised (non-finite ones take the worst finite value).
The length scale is refitted by marginal likelihood over a log grid whenever the number of points
reaches a power of two. The acquisition `μ + √β·σ` is maximised over uniform candidates plus
Gaussian perturbations of the best points; a batch takes the top `n` distinct candidates.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.spaces import Box

__all__ = ["GPUCB", "GPUCBState"]


class GPUCBState(NamedTuple):
    points: jax.Array  # [capacity, d] in the unit cube; 0 past count
    values: jax.Array  # [capacity] raw values; −inf past count and when non-finite
    count: jax.Array  # [] int32
    log_lengthscale: jax.Array  # [] float32, in unit-cube units


@dataclasses.dataclass(frozen=True)
class GPUCB:
    space: Box
    beta: float = 4.0  # UCB weight: the acquisition is μ + √β·σ
    noise: float = 1e-3  # observation noise added to the kernel's diagonal
    capacity: int = 1000
    num_candidates: int = 512  # uniform and perturbed candidates the acquisition is maximised over
    num_lengthscales: int = 10  # log-grid points searched when the length scale is refitted

    jittable = True

    def __post_init__(self):
        if not (isinstance(self.beta, (int, float)) and self.beta >= 0):
            raise ValueError(f"GPUCB: beta must be >= 0, got {self.beta!r}")
        if not (isinstance(self.noise, (int, float)) and self.noise > 0):
            raise ValueError(f"GPUCB: noise must be > 0, got {self.noise!r}")
        if not isinstance(self.capacity, int) or self.capacity < 2:
            raise ValueError(f"GPUCB: capacity must be an integer >= 2, got {self.capacity!r}")

    def init(self, key: jax.Array | None = None) -> GPUCBState:
        del key
        return GPUCBState(
            points=jnp.zeros((self.capacity, self.space.dim), jnp.float32),
            values=jnp.full((self.capacity,), -jnp.inf, jnp.float32),
            count=jnp.zeros((), jnp.int32),
            log_lengthscale=jnp.log(jnp.asarray(0.2 * np.sqrt(self.space.dim), jnp.float32)),
        )

    def _unit(self, x: jax.Array) -> jax.Array:
        lo, hi = jnp.asarray(self.space.lo, jnp.float32), jnp.asarray(self.space.hi, jnp.float32)
        return (x - lo) / (hi - lo)

    def _fit(self, state: GPUCBState, log_ell: jax.Array):
        """Cholesky factor, weights and log marginal likelihood for one length scale."""
        valid = jnp.arange(self.capacity) < state.count
        finite = valid & jnp.isfinite(state.values)
        num = jnp.maximum(jnp.sum(finite), 1)
        worst = jnp.min(jnp.where(finite, state.values, jnp.inf))
        y = jnp.where(finite, state.values, jnp.where(valid & jnp.any(finite), worst, 0.0))
        mean = jnp.sum(jnp.where(valid, y, 0.0)) / jnp.maximum(jnp.sum(valid), 1)
        std = jnp.sqrt(jnp.sum(jnp.where(valid, (y - mean) ** 2, 0.0)) / num)
        y = jnp.where(valid, (y - mean) / jnp.where(std > 0, std, 1.0), 0.0)
        p = state.points
        sq = jnp.sum(p**2, -1)[:, None] - 2 * p @ p.T + jnp.sum(p**2, -1)[None, :]
        k = jnp.exp(-0.5 * jnp.maximum(sq, 0.0) / jnp.exp(2 * log_ell))
        pair = valid[:, None] & valid[None, :]
        k = jnp.where(pair, k, 0.0) + jnp.eye(self.capacity) * jnp.where(valid, self.noise, 1.0)
        chol = jnp.linalg.cholesky(k)
        alpha = jax.scipy.linalg.cho_solve((chol, True), y)
        lml = -0.5 * y @ alpha - jnp.sum(jnp.where(valid, jnp.log(jnp.diag(chol)), 0.0))
        return chol, alpha, jnp.where(jnp.isfinite(lml), lml, -jnp.inf)

    def ask(self, key: jax.Array, state: GPUCBState, n: int) -> tuple[jax.Array, GPUCBState]:
        """`n` distinct maximisers `[n, d]` of the UCB over sampled candidates; `key` is consumed."""
        return self._ask(key, state, int(n))

    @functools.partial(jax.jit, static_argnames=("self", "n"))
    def _ask(self, key: jax.Array, state: GPUCBState, n: int) -> tuple[jax.Array, GPUCBState]:
        k_uniform, k_local, k_first = jax.random.split(key, 3)
        count = state.count
        refit = (count >= 4) & ((count & (count - 1)) == 0)
        grid = jnp.log(jnp.geomspace(0.02, 1.0, self.num_lengthscales) * np.sqrt(self.space.dim)).astype(jnp.float32)

        def best_lengthscale(s):
            lml = jax.lax.map(lambda g: self._fit(s, g)[2], grid)
            return grid[jnp.argmax(lml)]

        log_ell = jax.lax.cond(refit, best_lengthscale, lambda s: s.log_lengthscale, state)
        state = state._replace(log_lengthscale=log_ell)
        chol, alpha, _ = self._fit(state, log_ell)
        d = self.space.dim
        m = max(self.num_candidates, 2 * n)
        uniform = jax.random.uniform(k_uniform, (m // 2, d))
        valid = jnp.arange(self.capacity) < count
        top = jax.lax.top_k(jnp.where(valid, state.values, -jnp.inf), 8)[1]
        around = state.points[top[jnp.arange(m - m // 2) % 8]]
        local = jnp.clip(around + jax.random.normal(k_local, (m - m // 2, d)) * jnp.exp(log_ell) * 0.3, 0.0, 1.0)
        cand = jnp.concatenate([uniform, local])
        sq = jnp.sum(cand**2, -1)[:, None] - 2 * cand @ state.points.T + jnp.sum(state.points**2, -1)[None, :]
        ks = jnp.where(valid[None, :], jnp.exp(-0.5 * jnp.maximum(sq, 0.0) / jnp.exp(2 * log_ell)), 0.0)
        mu = ks @ alpha
        v = jax.scipy.linalg.solve_triangular(chol, ks.T, lower=True)
        sigma = jnp.sqrt(jnp.maximum(1.0 - jnp.sum(v**2, 0), 0.0))
        ucb = jnp.where(count > 0, mu + jnp.sqrt(self.beta) * sigma, 0.0)
        ucb = jnp.where(jnp.isfinite(ucb), ucb, -jnp.inf)
        chosen = cand[jax.lax.top_k(ucb, n)[1]]
        lo, hi = jnp.asarray(self.space.lo, jnp.float32), jnp.asarray(self.space.hi, jnp.float32)
        first = jax.random.uniform(k_first, (n, d))
        unit = jnp.where(count > 0, chosen, first)
        return lo + unit * (hi - lo), state

    @functools.partial(jax.jit, static_argnames=("self",))
    def tell(self, state: GPUCBState, x: jax.Array, y: jax.Array) -> GPUCBState:
        n = y.shape[0]
        idx = state.count + jnp.arange(n)
        y = jnp.where(jnp.isfinite(y), y, -jnp.inf).astype(jnp.float32)
        return state._replace(
            points=state.points.at[idx].set(self._unit(jnp.asarray(x, jnp.float32)), mode="drop"),
            values=state.values.at[idx].set(y, mode="drop"),
            count=jnp.minimum(state.count + n, self.capacity).astype(jnp.int32),
        )
