"""A binary partition tree of the box as fixed-capacity arrays, shared by DOO and SOO (Munos 2011).

Cells are split in two along their widest dimension (in metric units) and evaluated at their centre.
Asking for `n` points splits cells until `n` unevaluated cells are pending, so a batch of proposals
is the same tree the sequential algorithm would grow, one split at a time.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from gtamp_jax.spaces import Box

EMPTY, PENDING, ASKED, LEAF, SPLIT = 0, 1, 2, 3, 4


class PartitionState(NamedTuple):
    lo: jax.Array  # [capacity, d] cell lower corners
    hi: jax.Array  # [capacity, d] cell upper corners
    value: jax.Array  # [capacity] value at the cell centre; −inf until told or when non-finite
    status: jax.Array  # [capacity] int32, one of EMPTY, PENDING, ASKED, LEAF, SPLIT
    depth: jax.Array  # [capacity] int32
    size: jax.Array  # [] int32, cells in use
    num_evals: jax.Array  # [] int32, values told
    sweep_depth: jax.Array  # [] int32, SOO's position in its sweep over depths
    sweep_best: jax.Array  # [] float32, SOO's best value expanded so far in this sweep


def new_tree(space: Box, capacity: int) -> PartitionState:
    d = space.dim
    lo = jnp.zeros((capacity, d), jnp.float32).at[0].set(jnp.asarray(space.lo, jnp.float32))
    hi = jnp.zeros((capacity, d), jnp.float32).at[0].set(jnp.asarray(space.hi, jnp.float32))
    return PartitionState(
        lo=lo,
        hi=hi,
        value=jnp.full((capacity,), -jnp.inf, jnp.float32),
        status=jnp.zeros((capacity,), jnp.int32).at[0].set(PENDING),
        depth=jnp.zeros((capacity,), jnp.int32),
        size=jnp.ones((), jnp.int32),
        num_evals=jnp.zeros((), jnp.int32),
        sweep_depth=jnp.zeros((), jnp.int32),
        sweep_best=jnp.full((), -jnp.inf, jnp.float32),
    )


def half_diagonal(weights: jax.Array, state: PartitionState) -> jax.Array:
    """`[capacity]` distance from each cell's centre to its corners under the metric `weights [d]`."""
    width = state.hi - state.lo
    return 0.5 * jnp.sqrt(jnp.sum(jnp.asarray(weights, jnp.float32) * width**2, -1))


def split(weights: ArrayLike, state: PartitionState, i: jax.Array) -> PartitionState:
    """Replace cell `i` by its two halves along its widest dimension under the metric `weights [d]`
    (a dimension of weight 0 is never split); a no-op when the tree is full."""
    capacity = state.value.shape[0]
    fits = state.size + 2 <= capacity
    lo, hi = state.lo[i], state.hi[i]
    j = jnp.argmax(jnp.asarray(weights, jnp.float32) * (hi - lo) ** 2)
    mid = 0.5 * (lo[j] + hi[j])
    a, b = state.size, state.size + 1
    idx = jnp.where(fits, jnp.stack([a, b]), capacity)
    new_lo = jnp.stack([lo, lo.at[j].set(mid)])
    new_hi = jnp.stack([hi.at[j].set(mid), hi])
    return state._replace(
        lo=state.lo.at[idx].set(new_lo, mode="drop"),
        hi=state.hi.at[idx].set(new_hi, mode="drop"),
        status=state.status.at[idx].set(PENDING, mode="drop").at[i].set(jnp.where(fits, SPLIT, state.status[i])),
        depth=state.depth.at[idx].set(state.depth[i] + 1, mode="drop"),
        size=jnp.where(fits, state.size + 2, state.size),
    )


def grow(
    space: Box,
    key: jax.Array,
    state: PartitionState,
    n: int,
    step: Callable[[PartitionState], PartitionState],
    max_steps: int,
    weights: ArrayLike | None = None,
    count: jax.Array | int | None = None,
) -> tuple[jax.Array, PartitionState]:
    """Run `step` (one move of the tree algorithm) until `n` cells are pending; return their centres.

    Before any cell is evaluated the shallowest pending cell is split instead, so a first batch of
    `n` proposals is a regular grid. Should the tree be full, the missing proposals are uniform and
    are not tracked. `weights` is the metric of the splits (the space's by default); `count ≤ n`, a
    traced number, asks for only the first `count` cells (the rest of the `n` rows are not tracked).
    """
    metric = space.weights if weights is None else weights
    wanted = n if count is None else count

    def pending(s: PartitionState) -> jax.Array:
        return jnp.sum(s.status == PENDING)

    def cond(carry):
        s, steps = carry
        return (pending(s) < wanted) & (steps < max_steps) & (s.size + 2 <= s.value.shape[0])

    def body(carry):
        s, steps = carry
        no_leaf = ~jnp.any(s.status == LEAF)
        shallowest = jnp.argmin(jnp.where(s.status == PENDING, s.depth, jnp.iinfo(jnp.int32).max))
        s = jax.lax.cond(no_leaf, lambda t: split(metric, t, shallowest), step, s)
        return s, steps + 1

    state, _ = jax.lax.while_loop(cond, body, (state, jnp.zeros((), jnp.int32)))
    capacity = state.value.shape[0]
    order = jnp.where(state.status == PENDING, jnp.arange(capacity), capacity)
    slots = jnp.sort(order)[:n]
    tracked = (slots < capacity) & (jnp.arange(n) < wanted)
    safe = jnp.minimum(slots, capacity - 1)
    centres = 0.5 * (state.lo[safe] + state.hi[safe])
    x = jnp.where(tracked[:, None], centres, space.sample(key, n))
    state = state._replace(status=state.status.at[jnp.where(tracked, slots, capacity)].set(ASKED, mode="drop"))
    return x, state


def record(state: PartitionState, y: jax.Array) -> PartitionState:
    """Give the asked cells, in the order they were asked, their values `y [n]`."""
    capacity = state.value.shape[0]
    n = y.shape[0]
    order = jnp.where(state.status == ASKED, jnp.arange(capacity), capacity)
    slots = jnp.sort(order)[:n]
    y = jnp.where(jnp.isfinite(y), y, -jnp.inf).astype(jnp.float32)
    return state._replace(
        value=state.value.at[slots].set(y, mode="drop"),
        status=state.status.at[slots].set(LEAF, mode="drop"),
        num_evals=state.num_evals + jnp.sum(slots < capacity).astype(jnp.int32),
    )


class PartitionOptimizer:
    """`init / ask / tell` of a partition-tree optimizer; a subclass (a frozen dataclass with `space`
    and `capacity`) defines one move of its algorithm, `step`, and a bound on moves per ask."""

    space: Box
    capacity: int
    jittable = True

    def init(self, key: jax.Array | None = None) -> PartitionState:
        del key
        return new_tree(self.space, self.capacity)

    def ask(self, key: jax.Array, state: PartitionState, n: int) -> tuple[jax.Array, PartitionState]:
        """Centres `[n, d]` of the next cells to evaluate; `key` is consumed only if the tree is full."""
        return self._ask(key, state, int(n))

    @functools.partial(jax.jit, static_argnames=("self", "n"))
    def _ask(self, key: jax.Array, state: PartitionState, n: int) -> tuple[jax.Array, PartitionState]:
        return grow(self.space, key, state, n, self.step, self.max_steps(n))

    @functools.partial(jax.jit, static_argnames=("self",))
    def tell(self, state: PartitionState, x: jax.Array, y: jax.Array) -> PartitionState:
        return record(state, y)

    def step(self, state: PartitionState) -> PartitionState:
        raise NotImplementedError

    def max_steps(self, n: int) -> int:
        raise NotImplementedError
