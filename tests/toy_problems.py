"""Small problems with known answers for the planner tests."""

import dataclasses

import jax.numpy as jnp
import numpy as np

from gtamp_jax import Box
from gtamp_jax.problem import Transition


@dataclasses.dataclass(frozen=True)
class TwoStep:
    """Depth 0 wants κ near (0.3, 0.8), depth 1 near 1 − κ_0; reward `base − ‖κ − target‖²`, feasible
    within 0.6 of the target. With base 1 the best plan returns 2; base −1 is the same skeleton made
    strictly worse."""

    base: float = 1.0
    horizon: int = 2
    discount: float = 1.0
    kappa_dim: int = 2

    def space(self, depth):
        return Box([0.0, 0.0], [1.0, 1.0])

    def init_state(self):
        return jnp.zeros(2, jnp.float32)

    def step(self, state, depth, kappa):
        target = jnp.where(depth == 0, jnp.array([0.3, 0.8]), 1.0 - state)
        sq = jnp.sum((kappa - target) ** 2)
        feasible = sq <= 0.36
        reward = (self.base - sq).astype(jnp.float32)
        return Transition(jnp.where(feasible, kappa, state), reward, feasible, feasible & (depth == 1))

    def heuristic(self, states, depth):
        return self.base * (self.horizon - np.asarray(depth, np.float64))  # the best reward at each depth left


@dataclasses.dataclass(frozen=True)
class Vee:
    """One operator on [0, 1]: reward −|κ − 0.3|, Lipschitz 1, every κ feasible and a goal."""

    horizon: int = 1
    discount: float = 1.0
    kappa_dim: int = 1

    def space(self, depth):
        return Box([0.0], [1.0])

    def init_state(self):
        return jnp.zeros(())

    def step(self, state, depth, kappa):
        return Transition(state, -jnp.abs(kappa[0] - 0.3).astype(jnp.float32), jnp.bool_(True), jnp.bool_(True))


@dataclasses.dataclass(frozen=True)
class Walls:
    """Every κ is infeasible."""

    horizon: int = 3
    discount: float = 1.0
    kappa_dim: int = 2

    def space(self, depth):
        return Box([0.0, 0.0], [1.0, 1.0])

    def init_state(self):
        return jnp.zeros(())

    def step(self, state, depth, kappa):
        return Transition(state, jnp.float32(-1.0), jnp.bool_(False), jnp.bool_(False))


class _Line:
    """κ on [0, 1]; an integer state starting at 0."""

    kappa_dim = 1

    def space(self, depth):
        return Box([0.0], [1.0])

    def init_state(self):
        return jnp.zeros((), jnp.int32)


@dataclasses.dataclass(frozen=True)
class Ones(_Line):
    """Every κ is feasible and earns 1; the horizon ends it."""

    horizon: int = 6
    discount: float = 0.9

    def step(self, state, depth, kappa):
        return Transition(state + 1, jnp.float32(1.0), jnp.bool_(True), depth + 1 >= self.horizon)


@dataclasses.dataclass(frozen=True)
class Corners:
    """`parts` parts of two coordinates each; a part passes when both of its coordinates are below
    `edge`, and a κ is feasible (earning 1, a goal at the horizon) when every part passes, in order.
    `screen` counts the parts that pass in order — exact here, so screened κ are never infeasible."""

    parts_per_kappa: int = 2
    edge: float = 0.3
    horizon: int = 2
    discount: float = 1.0

    @property
    def kappa_dim(self):
        return 2 * self.parts_per_kappa

    def space(self, depth):
        return Box([0.0] * self.kappa_dim, [1.0] * self.kappa_dim)

    def init_state(self):
        return jnp.zeros((), jnp.int32)

    def parts(self, depth):
        return self.parts_per_kappa

    def screen(self, state, depth, kappa):
        ok = jnp.all(kappa.reshape(self.parts_per_kappa, 2) < self.edge, axis=1)
        return jnp.sum(jnp.cumprod(ok)).astype(jnp.int32)

    def step(self, state, depth, kappa):
        feasible = self.screen(state, depth, kappa) == self.parts_per_kappa
        return Transition(
            state + 1,
            jnp.where(feasible, 1.0, -1.0).astype(jnp.float32),
            feasible,
            feasible & (depth + 1 >= self.horizon),
        )


@dataclasses.dataclass(frozen=True)
class Trap(_Line):
    """Depth 0: κ < 0.5 earns 1 and leads to a dead end (every depth-1 κ infeasible); κ ≥ 0.5 earns
    0.9 and leads to a goal worth 1 more. The best plan returns 1.9; a greedy max-backup search that
    keeps the dead end's first, optimistic value of 1 never explores the other branch."""

    horizon: int = 2
    discount: float = 1.0

    def step(self, state, depth, kappa):
        trap = kappa[0] < 0.5
        first = jnp.where(trap, 1.0, 0.9)
        feasible = jnp.where(depth == 0, True, state == 2)
        reward = jnp.where(depth == 0, first, jnp.where(feasible, 1.0, -2.0)).astype(jnp.float32)
        nxt = jnp.where(depth == 0, jnp.where(trap, 1, 2), state).astype(jnp.int32)
        return Transition(nxt, reward, feasible, feasible & (depth == 1))


@dataclasses.dataclass(frozen=True)
class Lure(_Line):
    """Depth 0: κ < 0.5 earns 4 and leads to a dead end (every depth-1 κ infeasible, −2: the plan
    returns 2); κ ≥ 0.5 earns 0.5 and leads to a goal worth 1 more (1.5). The best return is no goal."""

    horizon: int = 2
    discount: float = 1.0

    def step(self, state, depth, kappa):
        lure = kappa[0] < 0.5
        feasible = jnp.where(depth == 0, True, state == 2)
        reward = jnp.where(depth == 0, jnp.where(lure, 4.0, 0.5), jnp.where(feasible, 1.0, -2.0)).astype(jnp.float32)
        nxt = jnp.where(depth == 0, jnp.where(lure, 1, 2), state).astype(jnp.int32)
        return Transition(nxt, reward, feasible, feasible & (depth == 1))


@dataclasses.dataclass(frozen=True)
class Sliver(_Line):
    """Depth 0: every κ is feasible and earns 0, but only κ > 1 − `width` leaves a state from which the
    second step can succeed (earning 1, the goal); after any other first κ every second κ is infeasible
    (−1, the same for all, so nothing in the dead branch ranks one draw above another)."""

    width: float = 0.1
    horizon: int = 2
    discount: float = 1.0

    def step(self, state, depth, kappa):
        feasible = (depth == 0) | (state == 2)
        reward = jnp.where(depth == 0, 0.0, jnp.where(feasible, 1.0, -1.0)).astype(jnp.float32)
        nxt = jnp.where(depth == 0, jnp.where(kappa[0] > 1.0 - self.width, 2, 1), state).astype(jnp.int32)
        return Transition(nxt, reward, feasible, feasible & (depth == 1))


@dataclasses.dataclass(frozen=True)
class Needle(_Line):
    """At every depth only κ < `width` is feasible (earning 1; a goal at the horizon), the rest earn −1:
    a live node needs about 1 / `width` uniform tries for its first feasible κ."""

    width: float = 0.05
    horizon: int = 3
    discount: float = 1.0

    def step(self, state, depth, kappa):
        feasible = kappa[0] < self.width
        reward = jnp.where(feasible, 1.0, -1.0).astype(jnp.float32)
        return Transition(state + 1, reward, feasible, feasible & (depth + 1 >= self.horizon))


@dataclasses.dataclass(frozen=True)
class Bullseye:
    """One step in 6-D: reward −‖κ − target‖, every κ feasible, a goal within `radius` of the target —
    an optimum that only many κ at the root reach."""

    radius: float = 0.02
    horizon: int = 1
    discount: float = 1.0
    kappa_dim: int = 6

    def space(self, depth):
        return Box([0.0] * 6, [1.0] * 6)

    def init_state(self):
        return jnp.zeros((), jnp.int32)

    def step(self, state, depth, kappa):
        miss = jnp.linalg.norm(kappa - jnp.array([0.37, 0.61, 0.2, 0.8, 0.55, 0.44]))
        return Transition(state + 1, (-miss).astype(jnp.float32), jnp.bool_(True), miss < self.radius)


@dataclasses.dataclass(frozen=True)
class Unpadded:
    """A 1-D operator then a 3-D one, written without `kappa_dim`: the planners pad κ to the widest, 3.
    Depth 0 wants κ near 0.5, depth 1 near (0.2, 0.4, 0.6); feasible within 0.5."""

    horizon: int = 2
    discount: float = 1.0

    def space(self, depth):
        return Box([0.0], [1.0]) if depth == 0 else Box([0.0] * 3, [1.0] * 3)

    def init_state(self):
        return jnp.zeros((), jnp.float32)

    def step(self, state, depth, kappa):
        target = jnp.where(depth == 0, jnp.array([0.5, 0.0, 0.0]), jnp.array([0.2, 0.4, 0.6]))
        used = jnp.where(depth == 0, jnp.array([1.0, 0.0, 0.0]), 1.0)
        sq = jnp.sum(used * (kappa - target) ** 2)
        feasible = sq <= 0.25
        return Transition(state + 1.0, (1.0 - sq).astype(jnp.float32), feasible, feasible & (depth == 1))


@dataclasses.dataclass(frozen=True)
class Plateau:
    """One step on [0, 1]²: only κ within 0.02 of b = (0.8, 0.8) is feasible (a goal worth 1). An
    infeasible κ scores `0.35 − ‖κ − b‖ − 1` in b's basin and, nearer a = (0.2, 0.2), up to a flat −0.6
    within 0.3 of a: a climb that reaches a's plateau is higher than anything in b's basin and stops
    rising there."""

    horizon: int = 1
    discount: float = 1.0
    kappa_dim: int = 2

    def space(self, depth):
        return Box([0.0, 0.0], [1.0, 1.0])

    def init_state(self):
        return jnp.zeros((), jnp.int32)

    def step(self, state, depth, kappa):
        to_a, to_b = jnp.linalg.norm(kappa - 0.2), jnp.linalg.norm(kappa - 0.8)
        feasible = to_b < 0.02
        tail = jnp.maximum(jnp.minimum(0.4, 0.7 - to_a), 0.35 - to_b) - 1.0
        return Transition(state, jnp.where(feasible, 1.0, tail).astype(jnp.float32), feasible, feasible)
