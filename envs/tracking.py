"""A synthetic domain whose optimal κ depends on the state in a known way — for learning (seed §4–§5).

The state is the last κ taken (on the unit cube of the box; at the start the centre, or a point drawn
from the `instance` seed, so that instances differ). At every depth
the objective (Griewank or Rastrigin, peaked at the origin) is evaluated at κ − κ*(s), where the
optimum moves with the state,

    u*(s)_i = 0.5 + 0.3 · sin(2π · s_{(i+1) mod d} + φ_i),   κ* = lo + u* · (hi − lo),

(φ a fixed, seeded phase), so a learner must read the state to propose well. Thresholds, bonus and
the infeasible penalty are `envs.synthetic`'s. Because every state's optimum is reachable, the optimal
Q is known in closed form: Q*(s, κ) = r(s, κ) + (H − t − 1) · (max f + bonus) for a feasible κ (the
rest of the way taken optimally) and r(s, κ) for an infeasible one.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from envs.synthetic import INFEASIBLE_PENALTY, THRESHOLDS
from gtamp_jax import objectives
from gtamp_jax.problem import Transition
from gtamp_jax.spaces import Box

__all__ = ["Tracking", "TrackingState"]


class TrackingState(NamedTuple):
    depth: jax.Array  # [] int32
    last: jax.Array  # [dim] the last κ on the unit cube (0.5 at the start)


@dataclasses.dataclass(frozen=True)
class Tracking:
    """`objective` ("griewank" or "rastrigin") in `dim` dimensions over `horizon` depths."""

    objective: str = "griewank"
    dim: int = 3
    horizon: int = 5
    discount: float = 1.0
    instance: int = 0  # the start state: 0 the centre, else a seeded point of the cube

    def __post_init__(self):
        if self.objective not in ("griewank", "rastrigin") or (self.objective, self.dim) not in THRESHOLDS:
            raise ValueError(
                f"Tracking: objective must be griewank or rastrigin in 3, 10 or 20 dimensions, "
                f"got {self.objective}-{self.dim}"
            )
        if not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"Tracking: horizon must be an integer >= 1, got {self.horizon!r}")

    @property
    def kappa_dim(self) -> int:
        return self.dim

    @property
    def best_reward(self) -> float:
        """The reward of the optimal κ at any state."""
        return objectives.get(self.objective, self.dim).maximum + 100.0

    @property
    def phase(self) -> np.ndarray:
        return np.random.default_rng(1000 + self.dim).uniform(0.0, 2 * np.pi, self.dim).astype(np.float32)

    def space(self, depth: int) -> Box:
        return objectives.get(self.objective, self.dim).space

    def init_state(self) -> TrackingState:
        start = (
            np.full(self.dim, 0.5)
            if self.instance == 0
            else np.random.default_rng(self.instance).uniform(size=self.dim)
        )
        return TrackingState(jnp.zeros((), jnp.int32), jnp.asarray(start, jnp.float32))

    def optimum_unit(self, last: np.ndarray | jax.Array) -> np.ndarray | jax.Array:
        """u*(s) `[..., dim]` from the states' last κ `[..., dim]` (unit cube); NumPy or JAX arrays."""
        xp = jnp if isinstance(last, jax.Array) else np
        return 0.5 + 0.3 * xp.sin(2 * np.pi * xp.roll(last, -1, axis=-1) + self.phase)

    def _reward(self, last, kappa):
        box = self.space(0)
        opt = box.lo + self.optimum_unit(last) * (box.hi - box.lo)
        value = (
            objectives.get(self.objective, self.dim).fn((kappa - opt).reshape(-1, self.dim)).reshape(kappa.shape[:-1])
        )
        feasible = value >= THRESHOLDS[(self.objective, self.dim)]
        return jnp.where(feasible, value + 100.0, value - INFEASIBLE_PENALTY), feasible

    def step(self, state: TrackingState, depth: jax.Array, kappa: jax.Array) -> Transition:
        box = self.space(0)
        k = kappa[: self.dim]
        reward, feasible = self._reward(state.last, k)
        unit = jnp.clip((k - box.lo) / (box.hi - box.lo), 0.0, 1.0).astype(jnp.float32)
        nxt = TrackingState(jnp.where(feasible, state.depth + 1, state.depth), jnp.where(feasible, unit, state.last))
        return Transition(nxt, reward.astype(jnp.float32), feasible, feasible & (nxt.depth >= self.horizon))

    def q_star(self, states: TrackingState, depth: np.ndarray, kappa: np.ndarray) -> np.ndarray:
        """The optimal Q `[B]` of κ `[B, dim]` at `states` (batched) after `depth` operators."""
        reward, feasible = self._reward(jnp.asarray(states.last), jnp.asarray(kappa)[..., : self.dim])
        rest = (self.horizon - 1 - np.asarray(depth, np.float64)) * self.best_reward
        return np.where(np.asarray(feasible), np.asarray(reward, np.float64) + rest, np.asarray(reward, np.float64))

    def features(self, states: TrackingState) -> np.ndarray:
        """`[B, dim]`: the last κ on the unit cube."""
        return np.asarray(states.last, np.float32).reshape(-1, self.dim)
