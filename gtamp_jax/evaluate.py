"""The batched evaluator seam of the tree searches: `(states[K], depth[K], κ[K]) -> Transition[K]` in
one jitted `vmap(problem.step)` per problem; node states as NumPy tables, power-of-two batch sizes,
and compile-time accounting."""
from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np

from gtamp_jax.problem import Problem

__all__ = ["StateTable", "bucket", "evaluator", "pad", "timed"]


def bucket(n: int, least: int = 1) -> int:
    """The power of two ≥ `max(n, least)`: padded sizes keep the number of compiled shapes small."""
    return 1 << (max(n, least) - 1).bit_length()


def pad(a: np.ndarray, size: int) -> np.ndarray:
    """`a [m, ...]` padded to `[size, ...]` by repeating its first row."""
    return a if a.shape[0] == size else np.concatenate([a, np.repeat(a[:1], size - a.shape[0], axis=0)])


def timed(fn, *args, **kwargs):
    """`fn(*args)` and the seconds it took if it had to compile, else 0."""
    before = fn._cache_size()
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kwargs))
    return out, (time.perf_counter() - t0 if fn._cache_size() > before else 0.0)


_EVALUATORS: dict = {}


def evaluator(problem: Problem):
    """`jit(vmap(problem.step))`, kept per problem so that repeated searches compile once."""
    try:
        return _EVALUATORS.setdefault(problem, jax.jit(jax.vmap(problem.step)))
    except TypeError:  # an unhashable problem gets a fresh one
        return jax.jit(jax.vmap(problem.step))


class StateTable:
    """Node states as one pytree of NumPy arrays `[capacity, ...]` indexed by node id, doubling when full."""

    def __init__(self, root_state: Any, capacity: int = 256):
        self.rows = jax.tree.map(lambda a: np.repeat(np.asarray(a)[None], capacity, axis=0), root_state)

    def gather(self, nodes: np.ndarray) -> Any:
        return jax.tree.map(lambda a: a[nodes], self.rows)

    def put(self, nodes: np.ndarray, states: Any) -> None:
        need = int(nodes.max()) + 1
        size = jax.tree.leaves(self.rows)[0].shape[0]
        if need > size:
            grow = max(2 * size, need)
            self.rows = jax.tree.map(lambda a: np.concatenate([a, np.repeat(a[:1], grow - size, axis=0)]), self.rows)
        for table, value in zip(jax.tree.leaves(self.rows), jax.tree.leaves(states)):
            table[nodes] = value

    def used(self, n: int) -> Any:
        return jax.tree.map(lambda a: a[:n].copy(), self.rows)
