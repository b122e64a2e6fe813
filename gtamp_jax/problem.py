"""The problem protocol every planner and domain shares (seed §1).

A plan skeleton fixes one operator per depth; each leaves continuous parameters κ open. A problem
gives the κ space at each depth and a pure, vmap-able transition. κ of different operators share one
array padded to the widest operator (`kappa_dim`); `space(depth)` says how many entries are real.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import jax

from gtamp_jax.spaces import Box

__all__ = ["Problem", "Transition"]


class Transition(NamedTuple):
    """What one operator does to a state: `step(state, depth, κ) -> Transition`."""

    state: Any  # the next state pytree (the unchanged state when infeasible)
    reward: jax.Array  # [] float32
    feasible: jax.Array  # [] bool; an infeasible κ is a dead end (§3.1), never an error
    goal: jax.Array  # [] bool; the next state satisfies the goal


@runtime_checkable
class Problem(Protocol):
    """A skeleton's continuous search problem.

    `horizon`: number of operators. `discount`: γ in `Σ γ^t r_t`. `kappa_dim`: width of the padded κ
    array. `space(depth)`: the `Box` of the operator at `depth` (its `dim` ≤ `kappa_dim`; entries past
    it are ignored). `init_state()`: the root state pytree. `step(state, depth, kappa)`: pure JAX,
    traceable with `depth` a traced int32 and `kappa` of shape `[kappa_dim]`, so planners can
    `vmap` it over a batch of leaves.
    """

    horizon: int
    discount: float
    kappa_dim: int

    def space(self, depth: int) -> Box: ...

    def init_state(self) -> Any: ...

    def step(self, state: Any, depth: jax.Array, kappa: jax.Array) -> Transition: ...
