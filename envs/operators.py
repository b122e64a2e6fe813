"""Pick, place and k-place: their κ spaces and what a κ does, batched in NumPy.

Each operator maps a batch of world states and κ to the configurations that decide it (handed to a
checker), the base motion it needs (handed to the roadmap) and the state it leaves. Geometry is 2.5-D:
objects stand on the floor and keep their height; the base moves in (x, y, yaw).

- `pick(object)`, κ = (approach α, depth, height, distance, angle φ, facing ψ): the base stands at angle φ
  around the object, its front edge `distance` × reach beyond the object's bounding circle, turned ψ
  off facing it; the gripper leaves the base's front edge at yaw α and must
  meet the object within reach, going `depth` of the object's smaller half-extent into it, at `height` of
  the object's height. The hand must be empty. The object then rides rigidly with the base.
- `place(object, region)`, κ = (x, y, yaw) of the object inside the region; the base pose follows from
  the grasp. The object's footprint must lie inside the region.
- `k-place(objects, region)`: k (pick at a fixed κ, place) pairs in one action, κ of 3k numbers.
- `fit(object, κ = (x, y, yaw), region)`: not a robot action — the object is set down at κ if its
  footprint lies in the region and overlaps no wall and no other object (exact rectangle tests; objects
  stand upright on the floor). `room` uses it to ask whether a placement still leaves room for the
  objects that follow it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from envs.checks import Configs
from envs.spec import Spec, corners, overlap_boxes

__all__ = [
    "Operator",
    "PICK_BOX",
    "World",
    "pick",
    "fit",
    "holding_at",
    "room",
    "place",
    "place_box",
    "to_base",
    "to_world",
]

PICK_LO = np.array([-np.pi / 6, 0.0, 0.2, 0.0, -np.pi, -np.pi / 6])
PICK_HI = np.array([np.pi / 6, 1.0, 0.8, 1.0, np.pi, np.pi / 6])
PICK_BOX = (PICK_LO, PICK_HI)


class World(NamedTuple):
    """A G-TAMP state, batched along a leading axis on the host (NumPy) and single inside JAX (traced)."""

    robot: Any  # [3] base x, y, yaw
    arm: Any  # [3] gripper yaw, extension, height (zeros: retracted)
    objects: Any  # [N, 3] x, y, yaw
    held: Any  # [] int32, -1 when the hand is empty
    carry: Any  # [3] the held object's pose in the base frame
    placed: Any  # [N] bool: in its key region by a place of the plan
    cleared: Any  # [] bool: the last place took its object out of the problem's volume (fetching)


@dataclasses.dataclass(frozen=True)
class Operator:
    """One skeleton step: `kind` "pick", "place" or "kplace" of `objects` (indices), into `region`."""

    kind: str
    objects: tuple[int, ...]
    region: str | None = None

    @property
    def into(self) -> str:
        """The region a place or k-place sets its objects down in."""
        if self.region is None:
            raise ValueError(f"{self.kind}{self.objects}: a {self.kind} needs a region")
        return self.region

    @property
    def dim(self) -> int:
        return {"pick": 6, "place": 3}.get(self.kind, 3 * len(self.objects))


def to_world(base: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Poses `local [..., 3]` in the frames `base [..., 3]` as world poses."""
    c, s = np.cos(base[..., 2]), np.sin(base[..., 2])
    x = base[..., 0] + c * local[..., 0] - s * local[..., 1]
    y = base[..., 1] + s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y, _wrap(base[..., 2] + local[..., 2])], -1)


def to_base(base: np.ndarray, world: np.ndarray) -> np.ndarray:
    """World poses `world [..., 3]` in the frames `base [..., 3]`."""
    c, s = np.cos(base[..., 2]), np.sin(base[..., 2])
    dx, dy = world[..., 0] - base[..., 0], world[..., 1] - base[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, _wrap(world[..., 2] - base[..., 2])], -1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def holding_at(target: np.ndarray, carry: np.ndarray) -> np.ndarray:
    """The base poses `[..., 3]` that hold an object carried at `carry` (base frame) at world pose `target`."""
    c, s = np.cos(carry[..., 2]), np.sin(carry[..., 2])
    inverse = np.stack(
        [-carry[..., 0] * c - carry[..., 1] * s, carry[..., 0] * s - carry[..., 1] * c, -carry[..., 2]], -1
    )
    return to_world(target, inverse)


def place_box(spec: Spec, region: str) -> tuple[np.ndarray, np.ndarray]:
    """The κ box of a place into `region`: its (x, y) extent and a full turn."""
    r = spec.regions[region]
    return np.array([r.lo[0], r.lo[1], -np.pi]), np.array([r.hi[0], r.hi[1], np.pi])


class Decided(NamedTuple):
    """What an operator needs checked, and the state it leaves when everything holds."""

    ok: np.ndarray  # [B] geometric conditions that need no engine (hit, reach, inside the region)
    config: Configs  # [B] the configuration at the operator's end pose
    goal_base: np.ndarray  # [B, 3] the base pose the motion must reach
    motion: Configs  # [B] template for the motion: objects, gripper and carried object on the way
    after: World  # [B] the next state
    placed: np.ndarray  # [B] int: objects newly in their key region
    settle: np.ndarray  # [B] int: the object left standing (to settle), -1 for none


def _ray_box(
    origin: np.ndarray, direction: np.ndarray, center: np.ndarray, yaw: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit distances of 2-D rays through oriented rectangles (entry > exit: a miss)."""
    local_o = to_base(
        np.concatenate([center, yaw[..., None]], -1), np.concatenate([origin, np.zeros_like(origin[..., :1])], -1)
    )[..., :2]
    c, s = np.cos(-yaw), np.sin(-yaw)
    d = np.stack([c * direction[..., 0] - s * direction[..., 1], s * direction[..., 0] + c * direction[..., 1]], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - local_o) / d
        t2 = (half - local_o) / d
    lo = np.where(np.abs(d) < 1e-12, np.where(np.abs(local_o) <= half, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(np.abs(d) < 1e-12, np.where(np.abs(local_o) <= half, np.inf, -np.inf), np.maximum(t1, t2))
    return lo.max(-1), hi.min(-1)


def pick(spec: Spec, state: World, obj: np.ndarray, kappa: np.ndarray) -> Decided:
    """Pick object `obj [B]` with κ `kappa [B, 6]` from `state` (batched)."""
    b = len(obj)
    rows = np.arange(b)
    size = np.array([o.size for o in spec.objects], np.float64)[obj]  # [B, 3]
    length, reach = spec.robot.footprint[0], spec.robot.reach
    alpha, depth, height, dist, phi, psi = kappa.T
    pose = state.objects[rows, obj]  # [B, 3]
    radius = 0.5 * np.hypot(size[:, 0], size[:, 1])
    rho = radius + dist * reach
    base = np.stack(
        [
            pose[:, 0] + (length / 2 + rho) * np.cos(phi),
            pose[:, 1] + (length / 2 + rho) * np.sin(phi),
            _wrap(phi + np.pi + psi),
        ],
        -1,
    )
    pivot = base[:, :2] + (length / 2) * np.stack([np.cos(base[:, 2]), np.sin(base[:, 2])], -1)
    heading = base[:, 2] + alpha
    t_in, t_out = _ray_box(
        pivot, np.stack([np.cos(heading), np.sin(heading)], -1), pose[:, :2], pose[:, 2], size[:, :2] / 2
    )
    grip = depth * size[:, :2].min(-1) / 2
    extension = np.maximum(t_in, 0.0) + grip
    ok = (t_in <= t_out) & (t_out > 0) & (extension <= reach) & (extension < t_out) & (state.held < 0)
    arm = np.stack([alpha, np.where(ok, extension, 0.0), height * size[:, 2]], -1)
    config = Configs(np.concatenate([base, arm], -1), state.objects, np.full(b, -1), np.zeros((b, 3)), obj)
    motion = Configs(
        np.concatenate([base, np.zeros((b, 3))], -1), state.objects, np.full(b, -1), np.zeros((b, 3)), np.full(b, -1)
    )
    after = state._replace(robot=base, arm=arm, held=obj.astype(state.held.dtype), carry=to_base(base, pose))
    return Decided(ok, config, base, motion, after, np.zeros(b, np.int64), np.full(b, -1))


def place(spec: Spec, state: World, obj: np.ndarray, region: str, key: np.ndarray, kappa: np.ndarray) -> Decided:
    """Place held object `obj [B]` at κ `kappa [B, 3]` in `region`; `key[b]`: `region` is its key region."""
    b = len(obj)
    rows = np.arange(b)
    size = np.array([o.size for o in spec.objects], np.float64)[obj]
    target = np.concatenate([kappa[:, :2], _wrap(kappa[:, 2:3])], -1)
    base = holding_at(target, state.carry)
    inside = spec.regions[region].contains(corners(target[:, :2], target[:, 2], size[:, :2] / 2))
    ok = inside & (state.held == obj)
    carrying = Configs(np.concatenate([base, state.arm], -1), state.objects, obj, state.carry, np.full(b, -1))
    motion = carrying._replace(robot=np.concatenate([state.robot, state.arm], -1))
    objects = state.objects.copy()
    objects[rows, obj] = target
    placed = state.placed.copy()
    newly = ok & key & ~placed[rows, obj]
    placed[rows, obj] |= key
    after = state._replace(
        robot=base,
        arm=np.zeros_like(state.arm),
        objects=objects,
        held=np.full_like(state.held, -1),
        carry=np.zeros_like(state.carry),
        placed=placed,
    )
    return Decided(ok, carrying, base, motion, after, newly.astype(np.int64), obj)


def fit(
    spec: Spec, state: World, obj: np.ndarray, region: str, kappa: np.ndarray, margin: float = 0.0
) -> tuple[World, np.ndarray]:
    """Set object `obj [B]` down at κ `kappa [B, 3]` in `region` where it fits, grown by `margin` on every
    side, beside the walls and the other objects (the held one excepted): the next states and whether it
    fits `[B]`."""
    b = len(obj)
    rows = np.arange(b)
    half = np.array([o.size[:2] for o in spec.objects], np.float64) / 2
    target = np.concatenate([kappa[:, :2], _wrap(kappa[:, 2:3])], -1)
    size = half[obj] + margin
    ok = spec.regions[region].contains(corners(target[:, :2], target[:, 2], size)) & (state.held != obj)
    at, yaw, size = target[:, None, :2], target[:, None, 2], size[:, None]
    hit = overlap_boxes(at, yaw, size, state.objects[..., :2], state.objects[..., 2], half[None])  # [B, N]
    n = np.arange(state.objects.shape[1])[None]
    ok &= ~(hit & (n != obj[:, None]) & (n != np.asarray(state.held)[:, None])).any(-1)
    if spec.walls:
        walls = [np.array([getattr(w, f) for w in spec.walls], np.float64)[None] for f in ("center", "yaw", "size")]
        ok &= ~overlap_boxes(at, yaw, size, walls[0], walls[1], walls[2][..., :2] / 2).any(-1)
    objects = state.objects.copy()
    objects[rows, obj] = np.where(ok[:, None], target, objects[rows, obj])
    return state._replace(objects=objects), ok


def room(
    spec: Spec, state: World, objects: tuple[int, ...], region: str, step: float = 0.025, margin: float = 0.1
) -> np.ndarray:
    """Whether `objects` can still all be set down in `region` after `state` `[B]`, each with `margin`
    metres of clearance for the robot to place it: each in turn at the lowest-then-leftmost pose that
    fits (a grid of `step` metres, at 0 and 90 degrees) — the bottom-left rule of packing, a sufficient
    test: True means room is left."""
    r = spec.regions[region]
    xs = np.arange(r.lo[0], r.hi[0] + 1e-9, step)
    ys = np.arange(r.lo[1], r.hi[1] + 1e-9, step)
    gy, gx, gk = np.meshgrid(ys, xs, np.array([0.0, np.pi / 2]), indexing="ij")  # bottom (y) first, then left (x)
    grid = np.stack([gx.ravel(), gy.ravel(), gk.ravel()], -1)  # [C, 3]
    b, c = len(state.held), len(grid)
    ok = np.ones(b, bool)
    for o in objects:
        flat = World(*(np.repeat(np.asarray(a), c, 0) for a in state))
        _, fits = fit(spec, flat, np.full(b * c, o), region, np.tile(grid, (b, 1)), margin)
        fits = np.asarray(fits, bool).reshape(b, c)
        fitted = np.any(fits, axis=-1)
        ok &= fitted
        first = np.argmax(fits, -1)
        objects_now = state.objects.copy()
        objects_now[np.arange(b), o] = np.where(fitted[:, None], grid[first], objects_now[np.arange(b), o])
        state = state._replace(objects=objects_now)
    return ok
