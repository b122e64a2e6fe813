"""Uniform random search: the floor every other optimizer must clear."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from gtamp_jax.spaces import Box

__all__ = ["Uniform", "UniformState"]


class UniformState(NamedTuple):
    count: jax.Array  # [] int32, points told


@dataclasses.dataclass(frozen=True)
class Uniform:
    """Independent uniform proposals over `space`."""

    space: Box
    jittable = True

    def init(self, key: jax.Array | None = None) -> UniformState:
        del key
        return UniformState(count=jnp.zeros((), jnp.int32))

    def ask(self, key: jax.Array, state: UniformState, n: int) -> tuple[jax.Array, UniformState]:
        """`n` uniform points `[n, d]`; `key` is consumed."""
        return self.space.sample(key, n), state

    def tell(self, state: UniformState, x: jax.Array, y: jax.Array) -> UniformState:
        return UniformState(count=state.count + jnp.asarray(y).shape[0])
