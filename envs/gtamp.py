"""A G-TAMP spec as a problem of the shared protocol (`gtamp_jax.problem.Problem`).

The skeleton is a list of operators (by default pick then place of every task object in the task's
order). `step` is pure JAX on the outside — planners `jit(vmap(step))` it like any problem — and hands
the whole batch to the host through one `jax.pure_callback`, where the operators' geometry runs in NumPy,
the collision verdicts come from the chosen engine ("mujoco" or "mjx") and base motions from the lazy
roadmap. Rewards: `placed` per object newly in its key region, minus `length` per metre of motion
(`envs.motion` cost); an infeasible κ scores `infeasible` and ends the branch. `screen` runs the same
geometry and end configurations without the motions, for searches that screen candidates first.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from envs import broadphase, checks, motion, operators
from envs.operators import Operator, World
from envs.scene import Scene, build
from envs.spec import Spec, corners, overlap
from gtamp_jax.problem import Transition
from gtamp_jax.spaces import Box

__all__ = ["GTAMP", "Rewards", "default_skeleton"]


@dataclasses.dataclass(frozen=True)
class Rewards:
    placed: float = 1.0  # per object newly inside its key region
    length: float = 0.02  # per unit of motion cost (a place is worth 50 m of driving)
    infeasible: float = -2.0  # an infeasible κ's reward (the branch ends)
    goal: float = 0.0  # extra on reaching the goal
    cleared: float = 0.0  # per object newly clear of the problem's `volume` (minus per object moved into it)


def default_skeleton(spec: Spec) -> list[Operator]:
    """Pick and place each task object into its key region, in the task's order."""
    out = []
    for g in spec.task:
        for name in g.objects:
            i = spec.index(name)
            out += [Operator("pick", (i,)), Operator("place", (i,), g.region)]
    return out


class GTAMP:
    """`GTAMP(spec, engine="mujoco")`: the protocol's problem for one skeleton of `spec`.

    `pick_kappa`: the fixed pick κ that k-place operators use for their objects. `estimate_motion`: score
    motions by straight-line cost without checking them (a roll-out's shortcut); the verdict of
    every configuration is still the engine's. `roadmap`: keyword arguments of `envs.motion.Roadmap`.
    `settle`: physics steps after each place (0: none); the place is infeasible when the object then
    moves more than `settle_tol` metres. `volume`: rectangles `[M, 4, 2]` (corners) that objects should
    be cleared from, scored by `Rewards.cleared` (a fetching domain's swept volume). `init`: the start
    state (one `World`, default the spec's start poses) — a subproblem starts where the last one ended.
    `share`: another problem on the same spec whose scene, checker and roadmap this one reuses.
    """

    def __init__(
        self,
        spec: Spec,
        engine: str = "mujoco",
        skeleton: Sequence[Operator] | None = None,
        rewards: Rewards = Rewards(),
        discount: float = 1.0,
        pick_kappa: Sequence[float] | None = None,
        estimate_motion: bool = False,
        roadmap: dict | None = None,
        settle: int = 0,
        settle_tol: float = 0.01,
        volume: np.ndarray | None = None,
        scene: Scene | None = None,
        init: World | None = None,
        share: GTAMP | None = None,
        **engine_options,
    ):
        self.volume = None if volume is None else np.asarray(volume, np.float64).reshape(-1, 4, 2)
        if settle < 0 or settle_tol <= 0:
            raise ValueError(f"settle must be >= 0 steps and settle_tol > 0 m, got {settle} and {settle_tol}")
        self.settle, self.settle_tol = int(settle), float(settle_tol)
        self.spec, self.rewards, self.discount = spec, rewards, float(discount)
        if share is not None:
            if share.spec != spec:
                raise ValueError("share: the shared problem must be on the same spec")
            self.scene, self.check, self.roadmap = share.scene, share.check, share.roadmap
        else:
            self.scene = scene or build(spec)
            self.check = checks.checker(self.scene, engine, **engine_options)
            self.roadmap = motion.Roadmap(self.scene, self.check, **(roadmap or {}))
        self.init = None if init is None else World(*(np.asarray(a) for a in init))
        self.skeleton = list(default_skeleton(spec) if skeleton is None else skeleton)
        if not self.skeleton:
            raise ValueError("skeleton: needs at least one operator")
        for t, op in enumerate(self.skeleton):
            if op.kind not in ("pick", "place", "kplace"):
                raise ValueError(f"skeleton[{t}].kind: {op.kind!r} is not one of 'pick', 'place', 'kplace'")
            chosen = type(self).resolve is not GTAMP.resolve  # a domain that picks the object by state (-1)
            if not op.objects or any(not (0 <= o < len(spec.objects) or (o == -1 and chosen)) for o in op.objects):
                raise ValueError(f"skeleton[{t}].objects: {op.objects} must name objects 0..{len(spec.objects) - 1}")
            if op.kind != "pick" and op.region not in spec.regions:
                raise ValueError(
                    f"skeleton[{t}].region: unknown region {op.region!r}; regions are {sorted(spec.regions)}"
                )
        self.horizon = len(self.skeleton)
        self.kappa_dim = max(op.dim for op in self.skeleton)
        self.estimate_motion = estimate_motion
        self.pick_kappa = np.array(pick_kappa if pick_kappa is not None else [0.0, 0.5, 0.5, 0.3, np.pi, 0.0])
        self.key = {spec.index(o): g.region for g in spec.task for o in g.objects}
        self.task_objects = np.array(sorted(self.key), np.int64)
        self.key_region = np.array([self.key.get(i, "") for i in range(len(spec.objects))], dtype=object)
        self.num_motion_checks = 0
        self.trace: list | None = None  # when a list, each feasible motion's path is appended (renders)
        self._estimated: GTAMP | None = None

    def estimated(self) -> GTAMP:
        """This problem with `estimate_motion` on, sharing its scene, checker and roadmap: VOOT's roll-outs
        step it (`Expansion.rollout_motion`) so that a fresh edge's first value plans no motion."""
        if self.estimate_motion:
            return self
        if self._estimated is None:
            self._estimated = copy.copy(self)
            self._estimated.estimate_motion = True
            self._estimated.num_motion_checks, self._estimated.trace = 0, None
        return self._estimated

    def space(self, depth: int) -> Box:
        op = self.skeleton[depth]
        if op.kind == "pick":
            return Box(*operators.PICK_BOX)
        lo, hi = operators.place_box(self.spec, op.into)
        k = len(op.objects) if op.kind == "kplace" else 1
        return Box(np.tile(lo, k), np.tile(hi, k))

    def init_state(self) -> World:
        if self.init is not None:
            return World(*(jnp.asarray(a) for a in self.init))
        n = len(self.spec.objects)
        return World(
            robot=jnp.asarray(self.spec.robot.start, jnp.float32),
            arm=jnp.zeros(3, jnp.float32),
            objects=jnp.asarray([o.pose for o in self.spec.objects], jnp.float32),
            held=jnp.asarray(-1, jnp.int32),
            carry=jnp.zeros(3, jnp.float32),
            placed=jnp.zeros(n, bool),
            cleared=jnp.asarray(False),
        )

    def step(self, state: World, depth: jax.Array, kappa: jax.Array) -> Transition:
        out_shape = Transition(
            jax.tree.map(lambda a: jax.ShapeDtypeStruct(jnp.shape(a), jnp.asarray(a).dtype), state),
            jax.ShapeDtypeStruct((), jnp.float32),
            jax.ShapeDtypeStruct((), jnp.bool_),
            jax.ShapeDtypeStruct((), jnp.bool_),
        )
        return jax.pure_callback(
            functools.partial(self._host, self.step_batch), out_shape, state, depth, kappa, vmap_method="broadcast_all"
        )

    def parts(self, depth: int) -> int:
        """How many parts the operator's κ has for `screen`: one per box of a k-place, else one."""
        op = self.skeleton[depth]
        return len(op.objects) if op.kind == "kplace" else 1

    def screen(self, state: World, depth: jax.Array, kappa: jax.Array) -> jax.Array:
        """How many of the operator's κ parts (`parts`), in order, pass their geometry and end
        configurations before any motion is planned — the reference's feasibility check: `step` can
        only find κ feasible when all of them pass, at a fraction of its cost, so searches may try
        several κ before committing one (`Expansion.attempts`). Pure JAX on the outside, like `step`."""
        return jax.pure_callback(
            functools.partial(self._host, self.screen_batch),
            jax.ShapeDtypeStruct((), jnp.int32),
            state,
            depth,
            kappa,
            vmap_method="broadcast_all",
        )

    def _host(self, batch_fn, state: World, depth: np.ndarray, kappa: np.ndarray):
        batched = np.ndim(depth) == 1
        if not batched:
            state, depth, kappa = jax.tree.map(lambda a: np.asarray(a)[None], (state, depth, kappa))
        out = batch_fn(World(*map(np.asarray, state)), np.asarray(depth), np.asarray(kappa))
        if not batched:
            out = jax.tree.map(lambda a: a[0], out)
        return out

    @staticmethod
    def _work(state: World) -> World:
        """A batch of states on the host, floats in double precision for the geometry."""
        return World(
            *(np.array(a, dtype=np.float64 if np.issubdtype(np.asarray(a).dtype, np.floating) else None) for a in state)
        )

    def screen_batch(self, state: World, depth: np.ndarray, kappa: np.ndarray) -> np.ndarray:
        """`screen` for a batch on the host: `[B]` int32."""
        work = self._work(state)
        passed = np.zeros(len(depth), np.int32)
        for t in np.unique(depth):
            rows = np.flatnonzero(depth == t)
            s = World(*(a[rows] for a in work))
            passed[rows] = self._decide_all(self.skeleton[int(t)], s, np.asarray(kappa[rows], np.float64))[4]
        return passed

    def step_batch(self, state: World, depth: np.ndarray, kappa: np.ndarray) -> Transition:
        """`step` for a batch on the host: `state` leaves `[B, ...]`, `depth [B]`, `kappa [B, kappa_dim]`."""
        return self.explain(state, depth, kappa)[0]

    def explain(self, state: World, depth: np.ndarray, kappa: np.ndarray) -> tuple[Transition, np.ndarray]:
        """`step_batch` and why each infeasible row is: `[B]` the first test it failed — "geometry" (reach,
        region, overlap), "end configuration", "settling", "motion" or a domain's own — "" where feasible."""
        b = len(depth)
        work = self._work(state)
        reward = np.zeros(b)
        feasible = np.ones(b, bool)
        why = np.full(b, "", dtype=object)
        nxt = World(*(a.copy() for a in work))
        for t in np.unique(depth):
            rows = np.flatnonzero(depth == t)
            op = self.skeleton[int(t)]
            s = World(*(a[rows] for a in work))
            after, ok, r, why[rows] = self.operate(op, s, np.asarray(kappa[rows], np.float64))
            for field, value in zip(nxt, after, strict=True):
                field[rows] = value
            feasible[rows], reward[rows] = ok, r
        goal = feasible & self.is_goal(nxt)
        if self.volume is not None and self.rewards.cleared:
            reward += self.rewards.cleared * (
                self.clear_of_volume(nxt.objects, nxt.held).sum(-1)
                - self.clear_of_volume(work.objects, work.held).sum(-1)
            )
        reward = np.where(feasible, reward + self.rewards.goal * goal, self.rewards.infeasible)

        def keep(new, old):
            return np.where(feasible.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)

        nxt = World(*(keep(n, np.asarray(o)).astype(np.asarray(o).dtype) for n, o in zip(nxt, state, strict=True)))
        return Transition(nxt, reward.astype(np.float32), feasible, goal), why

    def operate(self, op: Operator, s: World, k: np.ndarray) -> tuple[World, np.ndarray, np.ndarray, np.ndarray]:
        """One skeleton operator on a group of rows: (next states, feasible, reward, why infeasible — see
        `explain`). The cheapest tests decide first: every step's geometry and end configuration (a
        k-place's every box), then the motions of the rows still feasible, every step's in one batch
        (`_moves`): no motion is planned for a κ that geometry or an end configuration rules out."""
        before = s
        decided, s, ok, why = self._decide_all(op, s, k)[:4]
        moved, lengths = self._moves([(start, d) for _, _, start, d in decided], ok)
        why[ok & ~moved] = "motion"
        ok &= moved
        steps = [
            (kind, obj, np.where(ok, d.placed, 0), np.where(ok, length, 0.0))
            for (kind, obj, _, d), length in zip(decided, lengths, strict=True)
        ]
        s = World(*(np.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, o) for a, o in zip(s, before, strict=True)))
        return self.after(op, before, s, ok), ok, self.score(steps, before, s), why

    def _decide_all(
        self, op: Operator, s: World, k: np.ndarray
    ) -> tuple[list, World, np.ndarray, np.ndarray, np.ndarray]:
        """Every step of `op` decided (geometry, end configurations, settling), no motion yet: the
        steps `(kind, object, start state, decision)`, the state they leave, the rows feasible so far,
        why the others are not (`explain`) and how many of the κ's parts passed in order."""
        n = len(k)
        ok, decided, passed = np.ones(n, bool), [], np.zeros(n, np.int32)
        why = np.full(n, "", dtype=object)

        def decide(kind, obj, s, d, ok):
            decided.append((kind, obj, s, d))
            return self._decide(s, d, ok, why)

        if op.kind == "kplace":
            for j, o in enumerate(op.objects):
                obj = np.full(n, o)
                s = self.arrive(s, obj)
                s, ok = decide("pick", obj, s, operators.pick(self.spec, s, obj, np.tile(self.pick_kappa, (n, 1))), ok)
                place = self._place(s, obj, op.into, k[:, 3 * j : 3 * j + 3])
                s, ok = decide("place", obj, s, place, ok)
                passed += ok
        else:
            obj = self.resolve(op, s)
            if op.kind == "pick":
                s = self.arrive(s, obj)
                s, ok = decide("pick", obj, s, operators.pick(self.spec, s, obj, k[:, :6]), ok & (obj >= 0))
            else:
                place = self._place(s, obj, op.into, k[:, :3])
                s, ok = decide("place", obj, s, place, ok & (obj >= 0))
            passed += ok
        return decided, s, ok, why, passed

    def _place(self, s: World, obj: np.ndarray, region: str, k: np.ndarray) -> operators.Decided:
        """A place of `obj [B]` at κ `k [B, 3]`, feasible only where the domain admits the pose."""
        d = operators.place(self.spec, s, obj, region, self._key(obj, region), k)
        return d._replace(
            ok=d.ok & self.admissible(np.maximum(obj, 0), d.after.objects[np.arange(len(obj)), np.maximum(obj, 0)])
        )

    def admissible(self, obj: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Whether object `obj[b]` may be set down at pose `target [B, 3]` (a domain's keep-out zones): `[B]`."""
        return np.ones(len(obj), bool)

    def arrive(self, s: World, obj: np.ndarray) -> World:
        """The state in which object `obj[b]` is to be picked (a conveyor domain moves it into place)."""
        return s

    def resolve(self, op: Operator, s: World) -> np.ndarray:
        """The object `[B]` that `op` acts on in each state (a fixed one here; domains may choose by state)."""
        return np.full(len(s.held), op.objects[0])

    def score(
        self, steps: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]], before: World, after: World
    ) -> np.ndarray:
        """The reward of an operator from its steps `(kind, object, newly placed, motion length)` and the
        states before and after it."""
        return np.asarray(
            sum(self.rewards.placed * placed - self.rewards.length * length for _, _, placed, length in steps)
        )

    def after(self, op: Operator, before: World, after: World, ok: np.ndarray) -> World:
        """The state an operator leaves (domains may keep notes in it, as fetching's `cleared`)."""
        return after

    def is_goal(self, s: World) -> np.ndarray:
        """Every task object in its key region."""
        return s.placed[:, self.task_objects].all(-1)

    def clear_of_volume(self, objects: np.ndarray, held: np.ndarray) -> np.ndarray:
        """`[B, N]` bool: object n stands clear of every rectangle of `volume` (a held object counts as
        not clear: it is still to be put down)."""
        if self.volume is None:
            raise ValueError("clear_of_volume: this problem has no volume")
        half = np.array([o.size[:2] for o in self.spec.objects]) / 2
        quads = corners(objects[..., :2], objects[..., 2], np.broadcast_to(half, objects.shape[:-1] + (2,)))
        hit = overlap(quads[:, :, None], self.volume[None, None]).any(-1)
        mine = np.arange(objects.shape[1])[None] == np.asarray(held)[:, None]
        return ~hit & ~mine

    def _key(self, obj: np.ndarray, region: str) -> np.ndarray:
        """Whether `region` is the key region of each object of `obj [B]`."""
        return self.key_region[obj] == region

    def _decide(self, s: World, d: operators.Decided, alive: np.ndarray, why: np.ndarray) -> tuple[World, np.ndarray]:
        """An operator's geometry and end configuration on the rows still `alive` (its motion comes
        later, `_moves`), marking in `why` the test each row fails first: (the state it leaves, feasible so far)."""
        ok = alive & d.ok
        why[alive & ~ok & (why == "")] = "geometry"
        rows = np.flatnonzero(ok)
        if len(rows):
            ok[rows] = broadphase.checked(
                self.scene, self.check, checks.Configs(*(a[rows] for a in d.config)), self.check.tol
            )
            why[rows[~ok[rows]]] = "end configuration"
        rows = np.flatnonzero(ok & (d.settle >= 0))
        if self.settle and len(rows):
            rest = checks.Configs(
                d.config.robot[rows],
                d.after.objects[rows],
                np.full(len(rows), -1),
                np.zeros((len(rows), 3)),
                np.full(len(rows), -1),
            )
            ok[rows] = self.check.settle(rest, d.settle[rows], self.settle) <= self.settle_tol
            why[rows[~ok[rows]]] = "settling"
        after = World(
            *(np.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, o) for a, o in zip(d.after, s, strict=True))
        )
        return after, ok

    def _moves(self, steps: list[tuple[World, operators.Decided]], alive: np.ndarray) -> tuple[np.ndarray, list]:
        """The base motions of every step `(state, decision)` from its state to its decision's goal pose, on
        the rows `alive`, planned in one roadmap batch: (all of a row's motions feasible `[B]`, each step's
        lengths `[B]`)."""
        rows = np.flatnonzero(alive)
        ok = alive.copy()
        lengths = [np.zeros(len(alive)) for _ in steps]
        if not len(rows) or not steps:
            return ok, lengths
        starts = np.concatenate([s.robot[rows] for s, _ in steps])
        goals = np.concatenate([d.goal_base[rows] for _, d in steps])
        if self.estimate_motion:
            feasible, length = np.ones(len(starts), bool), motion.estimate(starts, goals)
        else:
            template = checks.Configs(
                *(np.concatenate([a[rows] for a in field]) for field in zip(*(d.motion for _, d in steps), strict=True))
            )
            m = self.roadmap.plan(starts, goals, template)
            self.num_motion_checks += m.checks
            feasible, length = m.feasible, np.where(m.feasible, m.length, 0.0)
            if self.trace is not None:
                self.trace.extend(m.paths[i] for i in range(len(starts)) if m.feasible[i])
        for j, part in enumerate(np.split(np.arange(len(starts)), len(steps))):
            ok[rows] &= feasible[part]
            lengths[j][rows] = length[part]
        return ok, lengths

    def replay(self, plan: Sequence[np.ndarray]) -> list[Transition]:
        """The transitions of `plan` (κ per depth) from the start, one per step, up to its first infeasible κ."""
        s = jax.tree.map(lambda a: np.asarray(a)[None], self.init_state())
        out = []
        for t, k in enumerate(plan):
            kappa = np.zeros((1, self.kappa_dim), np.float32)
            kappa[0, : len(k)] = np.asarray(k)[: self.kappa_dim]
            step = self.step_batch(World(*s), np.array([t]), kappa)
            out.append(step)
            if not step.feasible[0]:
                break
            s = step.state
        return out

    def features(self, s: World) -> np.ndarray:
        """`[B, 4 + 8N]` for learning: the base (x, y over the workspace size, cos and sin of its yaw),
        then per object its position in the base frame (over the workspace size, clipped to ±2), cos and
        sin of its yaw relative to the base, placed and held flags, and the offset from it to the centre
        of its key region (zeros for objects without one)."""
        s = World(*(np.asarray(a) for a in s))
        b, n = s.objects.shape[0], s.objects.shape[1]
        ws = self.spec.workspace
        size = max(ws.hi[0] - ws.lo[0], ws.hi[1] - ws.lo[1])
        robot = s.robot.astype(np.float64)
        base = np.stack(
            [
                (robot[:, 0] - ws.lo[0]) / size,
                (robot[:, 1] - ws.lo[1]) / size,
                np.cos(robot[:, 2]),
                np.sin(robot[:, 2]),
            ],
            -1,
        )
        local = operators.to_base(robot[:, None], s.objects.astype(np.float64))
        centre = np.array(
            [
                [(self.spec.regions[r].lo[i] + self.spec.regions[r].hi[i]) / 2 if r else 0.0 for i in (0, 1)]
                for r in self.key_region
            ]
        )
        has = np.array([bool(r) for r in self.key_region])
        to_key = np.where(has[None, :, None], centre[None] - s.objects[..., :2], 0.0) / size
        held = np.arange(n)[None] == np.asarray(s.held).reshape(b, 1)
        per = np.concatenate(
            [
                np.clip(local[..., :2] / size, -2, 2),
                np.cos(local[..., 2:]),
                np.sin(local[..., 2:]),
                np.asarray(s.placed, np.float64)[..., None],
                held[..., None],
                np.clip(to_key, -2, 2),
            ],
            -1,
        )
        return np.concatenate([base, per.reshape(b, -1)], -1).astype(np.float32)

    def describe(self) -> list[str]:
        """The skeleton in words, one line per depth."""

        def name(i):
            return self.spec.objects[i].name

        return [
            f"{op.kind}({', '.join(map(name, op.objects))}{', ' + op.region if op.region else ''})"
            for op in self.skeleton
        ]
