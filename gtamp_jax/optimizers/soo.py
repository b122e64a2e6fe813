"""SOO, Simultaneous Optimistic Optimization (Munos 2011): no Lipschitz constant needed.

Sweeps depths 0..h_max(t) (h_max = √t); at each depth it expands the best leaf if that leaf is at
least as good as every leaf expanded earlier in the sweep. Binary splits along the widest dimension.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from gtamp_jax.optimizers import partition
from gtamp_jax.optimizers.partition import LEAF, PartitionOptimizer, PartitionState
from gtamp_jax.spaces import Box

__all__ = ["SOO"]


@dataclasses.dataclass(frozen=True)
class SOO(PartitionOptimizer):
    space: Box
    capacity: int = 10_000

    def __post_init__(self):
        if not isinstance(self.capacity, int) or self.capacity < 3:
            raise ValueError(f"SOO: capacity must be an integer >= 3, got {self.capacity!r}")

    def step(self, s: PartitionState) -> PartitionState:
        """One depth of the sweep: expand its best leaf if no shallower expansion in this sweep beat it."""
        leaf = s.status == LEAF
        h = s.sweep_depth
        at_h = leaf & (s.depth == h)
        i = jnp.argmax(jnp.where(at_h, s.value, -jnp.inf))
        expand = jnp.any(at_h) & (s.value[i] >= s.sweep_best)
        s = jax.lax.cond(expand, lambda t: partition.split(self.space.weights, t, i), lambda t: t, s)
        best = jnp.where(expand, s.value[i], s.sweep_best)
        h_max = jnp.minimum(
            jnp.floor(jnp.sqrt(s.num_evals.astype(jnp.float32))).astype(jnp.int32),
            jnp.max(jnp.where(s.status == LEAF, s.depth, 0)),
        )
        restart = h + 1 > h_max
        return s._replace(sweep_depth=jnp.where(restart, 0, h + 1), sweep_best=jnp.where(restart, -jnp.inf, best))

    def max_steps(self, n: int) -> int:
        return 64 * (n + 1)
