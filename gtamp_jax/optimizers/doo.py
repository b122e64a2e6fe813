"""DOO, Deterministic Optimistic Optimization (Munos 2011) with binary splits along the widest dimension.

Expands the leaf maximising `f(centre) + λ·spread·half_diagonal/diameter`: the Lipschitz bound of
the cell, with λ in units of the observed value range per box diameter, as in VOO's optimistic form.
"""
from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.optimizers import partition
from gtamp_jax.optimizers.partition import LEAF, PartitionState
from gtamp_jax.spaces import Box

__all__ = ["DOO"]


@dataclasses.dataclass(frozen=True)
class DOO:
    space: Box
    lam: float = 0.1
    capacity: int = 10_000

    jittable = True

    def __post_init__(self):
        if not (isinstance(self.lam, (int, float)) and np.isfinite(self.lam) and self.lam >= 0):
            raise ValueError(f"DOO: lam must be a finite number >= 0, got {self.lam!r}")
        if not isinstance(self.capacity, int) or self.capacity < 3:
            raise ValueError(f"DOO: capacity must be an integer >= 3, got {self.capacity!r}")

    def init(self, key: jax.Array | None = None) -> PartitionState:
        del key
        return partition.init(self.space, self.capacity)

    def ask(self, key: jax.Array, state: PartitionState, n: int) -> tuple[jax.Array, PartitionState]:
        """Centres `[n, d]` of the next cells to evaluate; `key` is consumed only if the tree is full."""
        return self._ask(key, state, int(n))

    @functools.partial(jax.jit, static_argnames=("self", "n"))
    def _ask(self, key: jax.Array, state: PartitionState, n: int) -> tuple[jax.Array, PartitionState]:
        def step(s: PartitionState) -> PartitionState:
            leaf = s.status == LEAF
            finite = leaf & jnp.isfinite(s.value)
            top = jnp.max(jnp.where(finite, s.value, -jnp.inf))
            bottom = jnp.min(jnp.where(finite, s.value, jnp.inf))
            spread = jnp.where(top > bottom, top - bottom, 1.0)
            bound = s.value + self.lam * spread * partition.half_diagonal(self.space, s) / self.space.diameter
            return partition.split(self.space, s, jnp.argmax(jnp.where(leaf, bound, -jnp.inf)))

        return partition.ask(self.space, key, state, n, step, max_steps=n + 1)

    @functools.partial(jax.jit, static_argnames=("self",))
    def tell(self, state: PartitionState, x: jax.Array, y: jax.Array) -> PartitionState:
        return partition.tell(state, y)
