"""Object fetching among movable obstacles (the VOOT paper's NAMO domain) on the MuJoCo world.

The robot must fetch a target along a path computed once on the roadmap with every movable object
ignored; the footprint's sweep along that path is the volume to clear. Actions alternate pick (6-D κ)
and place (3-D κ, anywhere on the floor region) of the next obstacle: the first one in the volume in
path order (the target once the volume is clear). Rewards as the reference: a place that leaves its
obstacle clear of the volume earns min(1 / path length, 2), any other place max(−path length, −2), a
pick that follows a clearing place 1. Goal: the volume clear and the target in hand.
"""
from __future__ import annotations

import numpy as np

from envs import checks, operators, spec as specs
from envs.gtamp import GTAMP
from envs.operators import Operator, World
from envs.spec import Spec, corners

__all__ = ["FETCH_PICK", "Fetching", "NEXT"]

NEXT = -1  # an operator's object chosen by the state: the next obstacle in the volume, else the target
FETCH_PICK = (0.0, 0.5, 0.5, 0.2, np.pi, 0.0)  # how the fetch path ends: the base west of the target, facing it


class Fetching(GTAMP):
    """`Fetching(spec, target="target", region="floor", max_obstacles=None, engine="mujoco")`: pick and
    place up to `max_obstacles` obstacles (default: all movable objects but the target), then pick the
    target."""

    def __init__(self, spec: Spec | str, target: str = "target", region: str = "floor", max_obstacles: int | None = None,
                 engine: str = "mujoco", sweep_step: float = 0.1, **options):
        spec = specs.load(spec) if isinstance(spec, str) else spec
        if target not in [o.name for o in spec.objects]:
            raise ValueError(f"target: unknown object {target!r}; objects are {[o.name for o in spec.objects]}")
        if region not in spec.regions:
            raise ValueError(f"region: unknown region {region!r}; regions are {sorted(spec.regions)}")
        self.target = spec.index(target)
        n = len(spec.objects) - 1 if max_obstacles is None else int(max_obstacles)
        skeleton = [Operator(kind, (NEXT,), region if kind == "place" else None) for _ in range(n) for kind in ("pick", "place")]
        skeleton.append(Operator("pick", (self.target,)))
        super().__init__(spec, engine=engine, skeleton=skeleton, **options)
        self.path = self._fetch_path(sweep_step)
        half = np.array(spec.robot.footprint) / 2
        self.volume = corners(self.path[:, :2], self.path[:, 2], np.broadcast_to(half, (len(self.path), 2)))

    def _fetch_path(self, step: float) -> np.ndarray:
        """The roadmap path to the target's pick pose with every movable object out of the way, resampled
        every `step` metres."""
        s0 = World(*(np.asarray(a)[None].astype(np.float64 if np.asarray(a).dtype.kind == "f" else np.asarray(a).dtype)
                     for a in self.init_state()))
        goal = operators.pick(self.spec, s0, np.array([self.target]), np.array([FETCH_PICK])).goal_base
        n = len(self.spec.objects)
        far = np.stack([np.full(n, self.spec.workspace.hi[0] + 100.0) + 10.0 * np.arange(n), np.zeros(n), np.zeros(n)], -1)
        bare = checks.Configs(np.zeros((1, 6)), far[None], np.array([-1]), np.zeros((1, 3)), np.array([-1]))
        m = self.roadmap.plan(s0.robot, goal, bare)
        if not m.feasible[0]:
            raise ValueError(f"{self.spec.name}: no path to the target even with every movable object removed")
        out = [m.paths[0][0]]
        for a, b in zip(m.paths[0][:-1], m.paths[0][1:]):
            k = max(1, int(np.ceil(np.linalg.norm(b[:2] - a[:2]) / step)))
            out += [a + (b - a) * t for t in np.arange(1, k + 1) / k]
        return np.array(out)

    def blocking(self, objects: np.ndarray) -> np.ndarray:
        """`[B, N]` the first path index whose footprint each object overlaps (a large number if none;
        the target never blocks)."""
        half = np.array([o.size[:2] for o in self.spec.objects]) / 2
        quads = corners(objects[..., :2], objects[..., 2], np.broadcast_to(half, objects.shape[:-1] + (2,)))
        hit = specs.overlap(quads[:, :, None], self.volume[None, None])  # [B, N, M]
        first = np.where(hit.any(-1), hit.argmax(-1), np.iinfo(np.int32).max)
        first[:, self.target] = np.iinfo(np.int32).max
        return first

    def resolve(self, op: Operator, s: World) -> np.ndarray:
        if op.objects[0] != NEXT:
            return super().resolve(op, s)
        if op.kind == "place":
            return s.held.astype(np.int64)
        first = self.blocking(s.objects)
        nxt = first.argmin(-1)
        return np.where(first.min(-1) < np.iinfo(np.int32).max, nxt, self.target)

    def obstacles_remaining(self, s: World) -> np.ndarray:
        """Obstacles in the volume `[B]`, one in hand included."""
        inside = self.blocking(s.objects) < np.iinfo(np.int32).max
        held = (s.held >= 0) & (s.held != self.target)
        rows = np.arange(len(s.held))
        inside[rows[held], s.held[held]] = True
        return inside.sum(-1)

    def score(self, steps, before: World, after: World) -> np.ndarray:
        kind, obj, _, length = steps[0]
        if kind == "pick":
            return np.where(np.asarray(before.cleared, bool), 1.0, 0.0)
        clear = self.blocking(after.objects)[np.arange(len(obj)), np.maximum(obj, 0)] == np.iinfo(np.int32).max
        return np.where(clear, np.minimum(1.0 / np.maximum(length, 1e-9), 2.0), np.maximum(-length, -2.0))

    def after(self, op: Operator, before: World, after: World, ok: np.ndarray) -> World:
        if op.kind != "place":
            return after._replace(cleared=np.zeros_like(np.asarray(after.cleared, bool)))
        obj = np.maximum(self.resolve(op, before), 0)
        clear = self.blocking(after.objects)[np.arange(len(obj)), obj] == np.iinfo(np.int32).max
        return after._replace(cleared=clear)

    def is_goal(self, s: World) -> np.ndarray:
        return (s.held == self.target) & (self.obstacles_remaining(s) == 0)

    def describe(self) -> list[str]:
        name = lambda i: "next" if i == NEXT else self.spec.objects[i].name
        return [f"{op.kind}({', '.join(map(name, op.objects))}{', ' + op.region if op.region else ''})" for op in self.skeleton]
