"""DOO, Deterministic Optimistic Optimization (Munos 2011) with binary splits along the widest dimension.

Expands the leaf maximising `f(centre) + λ·spread·half_diagonal/diameter`: the Lipschitz bound of
the cell, with λ in units of the observed value range per box diameter, as in VOO's optimistic form.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.optimizers import partition
from gtamp_jax.optimizers.partition import LEAF, PartitionOptimizer, PartitionState
from gtamp_jax.spaces import Box

__all__ = ["DOO", "doo_step"]


def doo_step(s: PartitionState, weights: jax.Array, lam: float, diameter: float | jax.Array) -> PartitionState:
    """Split the leaf with the largest Lipschitz bound under the metric `weights [d]`."""
    leaf = s.status == LEAF
    finite = leaf & jnp.isfinite(s.value)
    top = jnp.max(jnp.where(finite, s.value, -jnp.inf))
    bottom = jnp.min(jnp.where(finite, s.value, jnp.inf))
    spread = jnp.where(top > bottom, top - bottom, 1.0)
    bound = s.value + lam * spread * partition.half_diagonal(weights, s) / diameter
    return partition.split(weights, s, jnp.argmax(jnp.where(leaf, bound, -jnp.inf)))


@dataclasses.dataclass(frozen=True)
class DOO(PartitionOptimizer):
    space: Box
    lam: float = 0.1  # weight of a cell's half-diagonal in its optimistic bound
    capacity: int = 10_000

    def __post_init__(self):
        if not (isinstance(self.lam, (int, float)) and np.isfinite(self.lam) and self.lam >= 0):
            raise ValueError(f"DOO: lam must be a finite number >= 0, got {self.lam!r}")
        if not isinstance(self.capacity, int) or self.capacity < 3:
            raise ValueError(f"DOO: capacity must be an integer >= 3, got {self.capacity!r}")

    def step(self, s: PartitionState) -> PartitionState:
        return doo_step(s, jnp.asarray(self.space.weights, jnp.float32), self.lam, self.space.diameter)

    def max_steps(self, n: int) -> int:
        return n + 1
