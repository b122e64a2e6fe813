"""Object fetching among movable obstacles (the VOOT paper's NAMO domain) on the MuJoCo world.

The robot must fetch a target along a path computed once on the roadmap with every movable object
ignored; the footprint's sweep along that path is the volume to clear. Actions alternate pick (6-D κ)
and place (3-D κ, anywhere on the floor region) of the next obstacle: the first one in the volume in
path order (the target once the volume is clear). Rewards as the reference: a place that leaves its
obstacle clear of the volume earns min(1 / path length, 2), any other place max(−path length, −2), a
pick that follows a clearing place 1. Goal: the volume clear and the target in hand.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from envs import checks, operators
from envs import spec as specs
from envs.gtamp import GTAMP
from envs.operators import Operator, World
from envs.spec import Spec, corners


def _resample(path: np.ndarray, step: float) -> np.ndarray:
    """`path [m, 3]` with poses at most `step` metres apart."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(b[:2] - a[:2]) / step)))
        out += [a + (b - a) * t for t in np.arange(1, k + 1) / k]
    return np.array(out)


def moved(spec: Spec, target: str, seed: int, shift: float = 0.2, turn: float = 0.5) -> Spec:
    """`spec` with every object but `target` moved by up to `shift` metres and `turn` radians (seeded),
    redrawn until the start layout is valid (inside the workspace, overlapping nothing)."""
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        objects = tuple(
            o
            if o.name == target
            else dataclasses.replace(
                o, pose=tuple(float(v) for v in np.asarray(o.pose) + rng.uniform(-1, 1, 3) * [shift, shift, turn])
            )
            for o in spec.objects
        )
        try:
            specs._check_layout(dataclasses.replace(spec, objects=objects))
        except ValueError:
            continue
        return dataclasses.replace(spec, objects=objects)
    raise ValueError(f"instance {seed}: no valid layout of {spec.name} found by moving its obstacles")


def sweep(spec: Spec, path: np.ndarray, carried: tuple[int, np.ndarray] | None = None) -> np.ndarray:
    """The rectangles `[M, 4, 2]` the robot's footprint — and the carried object (index, pose in the
    base frame) — cover along `path [m, 3]`."""
    half = np.array(spec.robot.footprint) / 2
    quads = corners(path[:, :2], path[:, 2], np.broadcast_to(half, (len(path), 2)))
    if carried is None:
        return quads
    obj, local = carried
    pose = operators.to_world(path, np.broadcast_to(np.asarray(local, np.float64), path.shape))
    held = corners(pose[:, :2], pose[:, 2], np.broadcast_to(np.array(spec.objects[obj].size[:2]) / 2, (len(path), 2)))
    return np.concatenate([quads, held])


def parked(spec: Spec, objects: np.ndarray, away: np.ndarray) -> np.ndarray:
    """Object poses `objects [..., N, 3]` with those of `away` (`[..., N]` bool) parked far outside the
    workspace, one apart from the next, where no motion meets them."""
    n = len(spec.objects)
    far = np.stack([np.full(n, spec.workspace.hi[0] + 100.0) + 10.0 * np.arange(n), np.zeros(n), np.zeros(n)], -1)
    return np.where(np.asarray(away, bool)[..., None], far, objects)


def fewest_crossed(
    plan: Callable[[np.ndarray], tuple[Any, float] | None],
    crossed: Callable[[Any], np.ndarray],
    movable: np.ndarray,
    limit: int = 4,
) -> tuple[Any, float] | None:
    """The motion whose swept volume crosses the fewest `movable` objects (`[N]` bool), length breaking
    ties: `plan(removed)` plans with the objects of `removed` (`[N]` bool) taken out of the world and the
    other movables in place (the shortest motion and its length, or None), `crossed(motion)` says which
    objects a motion's volume overlaps. The shortest path with every movable removed names the candidates; plans that
    take out fewer of them come first, up to subsets of `limit`, so a detour around an obstacle wins over
    moving it — every object in the volume costs a pick and a place."""
    first = plan(movable)
    if first is None:
        return None
    best = (int((crossed(first[0]) & movable).sum()), first[1], first)
    candidates = np.flatnonzero(crossed(first[0]) & movable)
    for k in range(min(len(candidates), limit + 1)):
        if best[0] <= k:
            break
        for subset in itertools.combinations(candidates.tolist(), k):
            removed = np.zeros_like(movable)
            removed[list(subset)] = True
            if (found := plan(removed)) is not None:
                count = int((crossed(found[0]) & movable).sum())
                if (count, found[1]) < best[:2]:
                    best = (count, found[1], found)
    return best[2]


__all__ = ["FETCH_PICK", "Fetching", "NEXT", "fewest_crossed", "moved", "parked", "sweep"]

NEXT = -1  # an operator's object chosen by the state: the next obstacle in the volume, else the target
FETCH_PICK = (0.0, 0.5, 0.5, 0.2, np.pi, 0.0)  # how the fetch path ends: the base west of the target, facing it


class Fetching(GTAMP):
    """`Fetching(spec, target="target", region="floor", max_obstacles=None, engine="mujoco")`: pick and
    place up to `max_obstacles` obstacles (default: all movable objects but the target), then pick the
    target.

    For a subproblem of a larger task: `movable` (indices; default every object but the target) are the
    objects that may be moved — the others never block and stay where they are when the path is
    computed; `path` (poses `[m, 3]`) replaces the fetch path as the motion to clear, with `carried`
    (object index, its pose in the base frame) swept along it; `keep_clear` (rectangles `[M, 4, 2]`) adds
    areas no obstacle may be left in; `fetch=False` ends at a clear volume with the hand empty, no pick of
    the target; `approach` are the angles around the target tried for the fetch path's end (the shortest
    path wins); `detour=True` takes the path that crosses the fewest movable objects instead, the shortest
    among those (`fewest_crossed`), so a subproblem of a larger task moves no obstacle it can go around.
    `instance` > 0 moves the obstacles (`moved`), so that instances differ. `forbidden`: names
    of regions where no obstacle may be set down (a place overlapping one is infeasible), the reference's
    forbidden zone; `keep_out` (rectangles `[M, 4, 2]`) likewise, where a larger task needs the floor later
    (the volumes of its later motions), while an object already standing there is no obstacle of this one.
    `reachable=True` (with `fetch=False`): a goal also needs a motion of the bare robot from where it
    stands to the target's pick pose that starts or ends the path, among the objects where they are — the
    last obstacle set down beside the robot can box it in, and the target's pick would be infeasible.
    """

    def __init__(
        self,
        spec: Spec | str,
        target: str = "target",
        region: str = "floor",
        max_obstacles: int | None = None,
        engine: str = "mujoco",
        sweep_step: float = 0.1,
        movable: Sequence[int] | None = None,
        path: np.ndarray | None = None,
        carried: tuple[int, np.ndarray] | None = None,
        keep_clear: np.ndarray | None = None,
        fetch: bool = True,
        approach: Sequence[float] = (np.pi,),
        instance: int = 0,
        forbidden: Sequence[str] = (),
        detour: bool = False,
        keep_out: np.ndarray | None = None,
        reachable: bool = False,
        **options,
    ):
        spec = specs.load(spec) if isinstance(spec, str) else spec
        if instance:
            spec = moved(spec, target, instance)
        if target not in [o.name for o in spec.objects]:
            raise ValueError(f"target: unknown object {target!r}; objects are {[o.name for o in spec.objects]}")
        if region not in spec.regions:
            raise ValueError(f"region: unknown region {region!r}; regions are {sorted(spec.regions)}")
        for name in forbidden:
            if name not in spec.regions:
                raise ValueError(f"forbidden: unknown region {name!r}; regions are {sorted(spec.regions)}")
        zones = [
            corners(
                np.array([(r.lo[0] + r.hi[0]) / 2, (r.lo[1] + r.hi[1]) / 2]),
                np.zeros(()),
                np.array([(r.hi[0] - r.lo[0]) / 2, (r.hi[1] - r.lo[1]) / 2]),
            )
            for r in (spec.regions[name] for name in forbidden)
        ]
        if keep_out is not None:
            zones += list(np.asarray(keep_out, np.float64).reshape(-1, 4, 2))
        self.forbidden = np.array(zones).reshape(-1, 4, 2)  # [Z, 4, 2] where no obstacle may be set down
        self.target, self.fetch = spec.index(target), bool(fetch)
        self.movable = np.zeros(len(spec.objects), bool)
        self.movable[list(movable) if movable is not None else range(len(spec.objects))] = True
        self.movable[self.target] = False
        n = int(self.movable.sum()) if max_obstacles is None else int(max_obstacles)
        skeleton = [
            Operator(kind, (NEXT,), region if kind == "place" else None) for _ in range(n) for kind in ("pick", "place")
        ]
        if self.fetch or not skeleton:
            skeleton.append(Operator("pick", (self.target,)))
        super().__init__(spec, engine=engine, skeleton=skeleton, **options)
        self.detour, self.sweep_step = bool(detour), sweep_step
        self.path = self._fetch_path(approach) if path is None else np.asarray(path, np.float64)
        self.pick_pose = self.path[-1 if path is None else 0].copy()  # the fetch path ends there, a carrying one starts
        self.reachable = bool(reachable)
        self.path = _resample(self.path, sweep_step)
        self.volume = sweep(spec, self.path, carried)
        if keep_clear is not None:
            self.volume = np.concatenate([self.volume, np.asarray(keep_clear, np.float64).reshape(-1, 4, 2)])

    def _fetch_path(self, approach: Sequence[float]) -> np.ndarray:
        """The shortest roadmap path to a pick pose of the target (base facing it from one of the
        `approach` angles) with every movable object out of the way (with `detour`, the one crossing
        the fewest movable objects)."""
        s0 = World(
            *(
                np.asarray(a)[None].astype(np.float64 if np.asarray(a).dtype.kind == "f" else np.asarray(a).dtype)
                for a in self.init_state()
            )
        )
        a = len(approach)
        k = np.tile(np.asarray(FETCH_PICK), (a, 1))
        k[:, 4] = approach
        goal = operators.pick(self.spec, World(*(np.repeat(v, a, 0) for v in s0)), np.full(a, self.target), k).goal_base

        def plan(removed: np.ndarray) -> tuple[np.ndarray, float] | None:
            m = self.roadmap.plan(np.repeat(s0.robot, a, 0), goal, self.without_movables(s0.objects, a, removed))
            if not m.feasible.any():
                return None
            best = int(np.argmin(np.where(m.feasible, m.length, np.inf)))
            return m.paths[best], float(m.length[best])

        found = (
            fewest_crossed(plan, lambda p: self.crossing(s0.objects[0], self.swept(p)), self.movable)
            if self.detour
            else plan(self.movable)
        )
        if found is None:
            raise ValueError(
                f"{self.spec.name}: no path to {self.spec.objects[self.target].name!r} even with every "
                "movable object removed"
            )
        return found[0]

    def swept(self, path: np.ndarray, carried: tuple[int, np.ndarray] | None = None) -> np.ndarray:
        """The volume `[M, 4, 2]` of `path` at this problem's sweep step."""
        return sweep(self.spec, _resample(path, self.sweep_step), carried)

    def crossing(self, objects: np.ndarray, volume: np.ndarray) -> np.ndarray:
        """`[N]` which objects (poses `[N, 3]`) overlap the rectangles `volume [M, 4, 2]`."""
        return ~specs.clear_of(self.spec, np.arange(len(self.spec.objects)), objects, volume)

    def without_movables(self, objects: np.ndarray, b: int, removed: np.ndarray | None = None) -> checks.Configs:
        """A bare-robot configuration template `[b]` with the movable objects (or those of `removed`, `[N]`
        bool) and the target parked far outside the workspace."""
        n = len(self.spec.objects)
        away = (self.movable if removed is None else np.asarray(removed, bool)).copy()
        away[self.target] = True
        objs = parked(self.spec, np.asarray(objects, np.float64).reshape(n, 3), away)
        return checks.configs(np.zeros((b, 6)), np.repeat(objs[None], b, 0))

    def blocking(self, objects: np.ndarray) -> np.ndarray:
        """`[B, N]` the first path index whose footprint each object overlaps (a large number if none;
        the target never blocks)."""
        half = np.array([o.size[:2] for o in self.spec.objects]) / 2
        quads = corners(objects[..., :2], objects[..., 2], np.broadcast_to(half, objects.shape[:-1] + (2,)))
        hit = specs.overlap(quads[:, :, None], self.volume[None, None])  # [B, N, M]
        first = np.where(hit.any(-1), hit.argmax(-1), np.iinfo(np.int32).max)
        first[:, ~self.movable] = np.iinfo(np.int32).max
        return first

    def admissible(self, obj: np.ndarray, target: np.ndarray) -> np.ndarray:
        """No object set down overlapping a `forbidden` region or a `keep_out` rectangle: `[B]` bool."""
        return specs.clear_of(self.spec, obj, target, self.forbidden)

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
        held = (s.held >= 0) & self.movable[np.maximum(s.held, 0)]
        rows = np.arange(len(s.held))
        inside[rows[held], s.held[held]] = True
        return inside.sum(-1)

    def score(
        self, steps: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]], before: World, after: World
    ) -> np.ndarray:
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
        done = (s.held == self.target) if self.fetch else (s.held < 0)
        done &= self.obstacles_remaining(s) == 0
        if self.reachable and done.any():
            rows = np.flatnonzero(done)
            b = len(rows)
            objects = np.asarray(s.objects, np.float64)[rows]
            template = checks.configs(np.zeros((b, 6)), objects)
            start = np.asarray(s.robot, np.float64)[rows, :3]
            done[rows] = self.roadmap.plan(start, np.repeat(self.pick_pose[None], b, 0), template).feasible
        return done

    def describe(self) -> list[str]:
        def name(i):
            return "next" if i == NEXT else self.spec.objects[i].name

        return [
            f"{op.kind}({', '.join(map(name, op.objects))}{', ' + op.region if op.region else ''})"
            for op in self.skeleton
        ]
