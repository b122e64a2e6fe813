"""VOOT's synthetic planning domains: the same benchmark function at every depth.

A κ whose value falls below the depth-independent threshold is infeasible (a dead end); a feasible κ
earns its value plus a bonus and moves one depth down. Scoring follows the reference for exact
comparison: feasible `f(κ) + bonus` (bonus 100, Shekel 1), infeasible `f(κ) − 2`, and the episode
stops there. Thresholds are the reference's for Rastrigin and Griewank; for our Shekel instance the
threshold keeps κ within roughly the width of a peak (values ≥ 0.05, the reference's role for it).

Griewank and Rastrigin peak at the centre of their boxes, which is the first point any partition
method (DOO, SOO) evaluates; so that DOOT cannot win by that accident, their optimum is moved by a
fixed, seeded `shift` (a fraction of the half-width per dimension, 0.25 by default; 0 restores the
reference's functions exactly). Values, and so the thresholds, are unchanged by the shift.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax import objectives
from gtamp_jax.problem import Transition
from gtamp_jax.spaces import Box

__all__ = ["Synthetic", "SyntheticState", "THRESHOLDS"]

THRESHOLDS = {
    ("rastrigin", 3): -10.0,
    ("rastrigin", 10): -40.0,
    ("rastrigin", 20): -100.0,
    ("griewank", 3): -2.0,
    ("griewank", 10): -50.0,
    ("griewank", 20): -50.0,
    ("shekel", 3): 0.05,
    ("shekel", 10): 0.05,
    ("shekel", 20): 0.05,
}
INFEASIBLE_PENALTY = 2.0
CENTRED = ("griewank", "rastrigin")


class SyntheticState(NamedTuple):
    depth: jax.Array  # [] int32, operators applied so far


@dataclasses.dataclass(frozen=True)
class Synthetic:
    """`objective` in `dim` dimensions at each of `horizon` depths."""

    objective: str
    dim: int
    horizon: int = 20
    discount: float = 1.0
    shift: float = 0.25

    def __post_init__(self):
        if (self.objective, self.dim) not in THRESHOLDS:
            allowed = ", ".join(f"{o}-{d}" for o, d in THRESHOLDS)
            raise ValueError(f"Synthetic: no threshold for {self.objective}-{self.dim}; choose one of {allowed}")
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"Synthetic: horizon must be an integer >= 1, got {self.horizon!r}")
        if not 0.0 <= self.discount <= 1.0:
            raise ValueError(f"Synthetic: discount must be in [0, 1], got {self.discount!r}")
        if not 0.0 <= self.shift < 1.0:
            raise ValueError(f"Synthetic: shift must be in [0, 1), got {self.shift!r}")

    @property
    def kappa_dim(self) -> int:
        return self.dim

    @property
    def threshold(self) -> float:
        return THRESHOLDS[(self.objective, self.dim)]

    @property
    def bonus(self) -> float:
        return 1.0 if self.objective == "shekel" else 100.0

    @property
    def optimum_offset(self) -> np.ndarray:
        """Where the optimum moved from the box centre, `[dim]` (zeros for Shekel)."""
        if self.objective not in CENTRED:
            return np.zeros(self.dim, np.float32)
        box = objectives.get(self.objective, self.dim).space
        signs = np.random.default_rng(self.dim).uniform(-1.0, 1.0, self.dim)
        return (self.shift * signs * (box.hi - box.lo) / 2).astype(np.float32)

    def space(self, depth: int) -> Box:
        return objectives.get(self.objective, self.dim).space

    def heuristic(self, states: SyntheticState, depth: np.ndarray) -> np.ndarray:
        """Admissible ĥ for sequence search: the best reward, value maximum + bonus, at every depth left."""
        best = objectives.get(self.objective, self.dim).maximum + self.bonus
        return best * (self.horizon - np.asarray(depth, np.float64))

    def init_state(self) -> SyntheticState:
        return SyntheticState(depth=jnp.zeros((), jnp.int32))

    def step(self, state: SyntheticState, depth: jax.Array, kappa: jax.Array) -> Transition:
        value = objectives.get(self.objective, self.dim).fn(kappa[None, : self.dim] - self.optimum_offset)[0]
        feasible = value >= self.threshold
        reward = jnp.where(feasible, value + self.bonus, value - INFEASIBLE_PENALTY)
        next_depth = jnp.where(feasible, state.depth + 1, state.depth)
        return Transition(
            state=SyntheticState(depth=next_depth),
            reward=reward.astype(jnp.float32),
            feasible=feasible,
            goal=feasible & (next_depth >= self.horizon),
        )
