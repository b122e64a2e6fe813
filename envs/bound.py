"""Lower bounds on the operations of a spec's plans (`docs/specs.md`: a plan's quality is its number of
robot operations): `lower_bound`, for the plans the chain builds, and `geometric_bound`, for every plan.

Every task object costs a pick and a place. An obstacle costs two more when no plan can leave it where it
stands: with it in place and every other movable object removed (which only frees the way), the motion
the chain plans for some task object — reaching a pick pose of it, or carrying it into its key region —
does not exist. Only obstacles in the volume of that motion planned with every movable removed are
candidates; an obstacle outside it leaves that motion free. The verdicts are the roadmap's at its grid
resolution, over the pick poses and the placements the chain itself tries (`envs.decompose`: the eight
approach angles, the placements of a 2.5 cm grid that fit), so the bound holds for plans built from them.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
from scipy import ndimage

from envs.decompose import APPROACH, DETOUR_CANDIDATES, Unsolvable, placing_path
from envs.fetching import Fetching
from envs.gtamp import GTAMP
from envs.operators import World
from envs.spec import Spec

__all__ = ["Bound", "geometric_bound", "lower_bound"]


@dataclasses.dataclass(frozen=True)
class Bound:
    """`operations`: 2 per task object plus 2 per obstacle in `necessary` (the ones every plan moves)."""

    operations: int
    task_objects: int
    necessary: tuple[str, ...]
    why: dict[str, str]  # per necessary obstacle: the motion it blocks


def lower_bound(spec: Spec, base: GTAMP | None = None, park: str | None = None, seed: int = 0) -> Bound:
    """The bound for `spec` from its start; `base` shares a built world (scene, checker and roadmap)."""
    base = base or GTAMP(spec)
    keys = {g.region for g in spec.task}
    park = park or next((r for r in spec.regions if r not in keys), next(iter(spec.regions)))
    world = World(*(np.asarray(a) for a in jax.tree.map(np.asarray, base.init_state())))
    obstacles = np.isin([o.name for o in spec.objects], spec.obstacles)
    why: dict[str, str] = {}
    task = [(name, goal.region) for goal in spec.task for name in goal.objects]
    for name, region in task:
        obj = spec.index(name)
        free, carry = _motions(base, world, name, region, park, None, seed)
        objects = np.asarray(world.objects, np.float64)
        candidates = free.crossing(objects, free.volume) & obstacles
        if carry is not None:
            candidates |= free.crossing(objects, free.swept(carry[0], (obj, carry[1]))) & obstacles
        for o in np.flatnonzero(candidates):
            blocker = spec.objects[o].name
            if blocker in why:
                continue
            others = [i for i in range(len(spec.objects)) if i != o]
            try:
                _, carried = _motions(base, world, name, region, park, others, seed)
            except ValueError:
                why[blocker] = f"every motion to a pick pose of {name}"
                continue
            if carried is None and carry is not None:
                why[blocker] = f"every motion carrying {name} into {region}"
    necessary = tuple(n for n in spec.obstacles if n in why)
    return Bound(2 * len(task) + 2 * len(necessary), len(task), necessary, {n: why[n] for n in necessary})


def _motions(
    base: GTAMP, world: World, name: str, region: str, park: str, movable: list[int] | None, seed: int
) -> tuple[Fetching, tuple[np.ndarray, np.ndarray] | None]:
    """The reaching motion's problem for `name` and its placing motion into `region` (path, carried pose;
    None where none exists) with the objects of `movable` removed (None: every movable object)."""
    spec = base.spec
    reach = Fetching(
        spec, target=name, region=park, fetch=False, approach=APPROACH, movable=movable, init=world, share=base
    )
    try:
        rng = np.random.default_rng(seed)
        return reach, placing_path(base, world, spec.index(name), region, reach, rng, candidates=DETOUR_CANDIDATES)
    except Unsolvable:
        return reach, None


def geometric_bound(spec: Spec, resolution: float = 0.025) -> Bound:
    """A bound that holds for every plan, from the geometry alone: 2 per task object outside its key
    region, plus 2 per obstacle that, with only the walls beside it, leaves the robot's start cut off from
    every base position that could pick some task object or set it down in its key region.

    Every relaxation errs towards reachable, so a plan of any κ needs at least this many operations: the
    base is its inscribed disk (any footprint covers it) shrunk by a grid cell, so every corridor the disk
    passes stays open on the `resolution` grid; a pick needs the base's centre within reach plus the
    footprint's and the object's half-diagonals of the object's centre and joined to it around the walls
    (footprint, gripper and object are one wall-free chain from the base's centre to the object's), a
    place likewise to a point of the region; walls and the obstacle are thinned by a cell across their
    smaller side, and every other movable object is removed, which only frees the way.
    Unlike `lower_bound` it asks nothing of the chain's approach angles, detours or placements."""
    lo, hi = np.asarray(spec.workspace.lo, np.float64), np.asarray(spec.workspace.hi, np.float64)
    xs, ys = (np.arange(lo[i] + resolution / 2, hi[i], resolution) for i in range(2))
    cells = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1)  # [X, Y, 2]
    robot = spec.robot
    disk = max(min(robot.footprint) / 2 - resolution, 0.0)
    inside = np.all((cells >= lo + disk) & (cells <= hi - disk), -1)
    walls = inside & ~np.any([_within(cells, w.center, w.yaw, np.asarray(w.size[:2]) / 2, disk) for w in spec.walls], 0)
    base = float(np.linalg.norm(robot.footprint)) / 2 + robot.reach
    start = np.linalg.norm(cells - np.asarray(robot.start[:2]), axis=-1) <= resolution
    halves = {o.name: float(np.linalg.norm(o.size[:2])) / 2 for o in spec.objects}
    thin = [(w.center, w.yaw, _thinned(np.asarray(w.size[:2]) / 2, resolution)) for w in spec.walls]
    open_ = ~np.any([_within(cells, c, yaw, half, 0) for c, yaw, half in thin], 0)
    task = []  # per task object outside its key region: its name, the region, where the base can be beside it
    for goal in spec.task:
        region = spec.regions[goal.region]
        for name in goal.objects:
            obj = spec.objects[spec.index(name)]
            if not _within(np.asarray(obj.pose[:2])[None], _centre(region), 0.0, _half(region), 0.0)[0]:
                near = np.linalg.norm(cells - np.asarray(obj.pose[:2]), axis=-1) <= base + halves[name]
                at = np.linalg.norm(cells - np.asarray(obj.pose[:2]), axis=-1) <= resolution
                into = _within(cells, _centre(region), 0.0, _half(region), 0.0)
                by = _within(cells, _centre(region), 0.0, _half(region), base + halves[name])
                task.append((name, goal.region, near, at, by, into))
    why: dict[str, str] = {}
    for name in spec.obstacles:
        o = spec.objects[spec.index(name)]
        half = np.asarray(o.size[:2]) / 2
        free = walls & ~_within(cells, o.pose[:2], o.pose[2], half, disk)
        clear = open_ & ~_within(cells, o.pose[:2], o.pose[2], _thinned(half, resolution), 0)
        reached = _joined(free, start)
        for task_object, region, near, at, by, into in task:
            if not (reached & _joined(clear & near, at)).any():
                why[name] = f"every base position that picks {task_object}"
                break
            if not (reached & _joined(clear & by, into)).any():
                why[name] = f"every base position that sets {task_object} down in {region}"
                break
    necessary = tuple(n for n in spec.obstacles if n in why)
    return Bound(2 * len(task) + 2 * len(necessary), len(task), necessary, {n: why[n] for n in necessary})


def _thinned(half: np.ndarray, by: float) -> np.ndarray:
    """A box's half extents thinned by `by` across its smaller side only, so that its ends still meet
    what they meet (a wall ending on the workspace's edge leaves no slot)."""
    out = half.copy()
    i = int(np.argmin(half))
    out[i] = max(out[i] - by, 0.0)
    return out


def _joined(mask: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """The cells of `mask` 8-connected within it to a cell of `seeds`."""
    labels = ndimage.label(mask, structure=np.ones((3, 3)))[0]  # pyright: ignore[reportIndexIssue] (an array and a count)
    return np.isin(labels, np.unique(labels[seeds & mask & (labels > 0)]))


def _centre(region) -> np.ndarray:
    return (np.asarray(region.lo, np.float64) + np.asarray(region.hi, np.float64)) / 2


def _half(region) -> np.ndarray:
    return (np.asarray(region.hi, np.float64) - np.asarray(region.lo, np.float64)) / 2


def _within(points: np.ndarray, centre, yaw: float, half: np.ndarray, margin: float) -> np.ndarray:
    """Whether `points [..., 2]` lie within `margin` of the rectangle at `centre` turned by `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    d = points - np.asarray(centre, np.float64)
    local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
    outside = np.maximum(np.abs(local) - half, 0.0)
    return np.linalg.norm(outside, axis=-1) < margin if margin > 0 else np.all(np.abs(local) <= half, -1)
