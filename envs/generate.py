"""Solvable G-TAMP specs generated from a seed: a store of task objects and a yard west of a hall, key
rooms east of it behind doorways, movable crates in doorways and in the hall.

    gtamp generate --seed N --objects M --out FILE.toml

Solvable by construction, and `Witness` says how: each key region is one column of slots against its
room's east wall, a slot per object sized from the largest of them plus `gap`, so the whole group fits
side by side at yaw 0; west of the column a lane of `LANE` metres (the base's length, its reach and a
margin) stays free of walls and slots, so the base stands square in front of every slot; doorways are
`DOOR` wide or more (the base, 0.5 × 0.4 m, turns inside a 0.64 m circle) and the hall `HALL` or more.
Task objects stand in columns in the store with a lane east of each; a crate in a doorway is reached from
the hall and parked in a free slot along the yard's south wall, one per crate, with the yard's
depth (`YARD`) free north of them to turn in; a store column's lane (`STORE_LANE`) leaves room to turn
with an object in the gripper. Any order of the task's groups
and, within an ordered group, its order works: a placement never enters the lane. A failure is the
solver's (or a spec the witness check refuses: `check`).

Seeds choose everything — rooms (1 to 4, at most 10 objects each), group sizes, ordered or not, object
sizes, how tight the slots are (`GAPS`), doorway and crate positions — and the same seed gives the same
spec. No corridors yet: every room opens onto the hall.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["GAPS", "Witness", "check", "generate", "to_toml", "write"]

DOOR = 1.0  # m, the narrowest doorway
HALL = 1.6  # m, the narrowest hall
LANE = 1.3  # m, free in front of a slot column or an object column: base length 0.5 + reach 0.45 + margin
WALL = 0.1  # m, wall thickness
GAPS = {"roomy": 0.3, "snug": 0.15, "tight": 0.06}  # m between neighbouring slots of a key region
STORE_PITCH = 0.6  # m added to an object's extent between objects of a store column
STORE_LANE = 2.0  # m free east of a store column: room to turn with an object in the gripper
YARD = 2.0  # m, the yard's depth (south of the store), open to the store along its whole width


@dataclasses.dataclass(frozen=True)
class Witness:
    """Why the spec is solvable: a final pose per task object inside its region (`placements`), a free
    pose in the yard per crate (`parking`), the crates that stand in a doorway (`blocking`, each moved
    once) and the operations of that plan (`operations`: 2 per task object and per blocking crate)."""

    placements: dict[str, tuple[float, float, float]]
    parking: dict[str, tuple[float, float, float]]
    blocking: tuple[str, ...]
    tightness: str

    @property
    def operations(self) -> int:
        return 2 * (len(self.placements) + len(self.blocking))


def _split(rng: np.random.Generator, total: int, parts: int, most: int) -> list[int]:
    """`total` into `parts` positive sizes of at most `most`, at random."""
    sizes = [1] * parts
    for _ in range(total - parts):
        open_ = [i for i in range(parts) if sizes[i] < most]
        sizes[int(rng.choice(open_))] += 1
    return sizes


def generate(seed: int, objects: int) -> tuple[dict[str, Any], Witness]:
    """The spec (as `envs.spec.parse` takes it) with `objects` task objects, and its witness."""
    if isinstance(objects, bool) or not isinstance(objects, int) or not 3 <= objects <= 30:
        raise ValueError(f"generate: objects must be an integer in [3, 30], got {objects!r}")
    rng = np.random.default_rng(seed)
    rooms = int(rng.integers(math.ceil(objects / 10), min(4, objects) + 1))
    groups = _split(rng, objects, rooms, 10)
    tightness = str(rng.choice(list(GAPS)))
    gap = GAPS[tightness]
    sizes = np.round(rng.uniform(0.2, 0.4, (objects, 2)), 2)
    names = [f"t{i + 1}" for i in range(objects)]

    # the key rooms, south to north: a slot column against the east wall, a lane west of it
    depth = float(sizes[:, 0].max()) + gap
    hall_w = round(float(rng.uniform(HALL, HALL + 0.6)), 2)
    room_w = LANE + depth + WALL
    heights, pitches, first = [], [], 0
    for n in groups:
        pitch = float(sizes[first : first + n, 1].max()) + gap
        heights.append(max(n * pitch + gap, DOOR + 0.7) + 2 * WALL)
        pitches.append(pitch)
        first += n
    rooms_h = sum(heights)

    # the store: object columns with a lane east of each, and the yard south of them
    crates = int(rng.integers(0, min(rooms + 1, 4) + 1))
    column_w = float(sizes[:, 0].max()) + STORE_LANE
    store_pitch = float(sizes[:, 1].max()) + STORE_PITCH
    height = max(rooms_h, YARD + 4 * store_pitch)
    per_column = int((height - YARD - 0.2) // store_pitch)
    columns = math.ceil(objects / per_column)
    store_w = max(columns * column_w + 0.2, 2.0, crates * 0.7 + 0.2)
    hall_x = store_w + WALL
    rooms_x = hall_x + hall_w + WALL
    width = rooms_x + room_w

    raw: dict[str, Any] = {
        "name": f"generated-{seed}-{objects}",
        "workspace": {"lo": [0.0, 0.0], "hi": [_r(width), _r(height)]},
        "robot": {"start": [_r(store_w - STORE_LANE / 2), _r(YARD + 0.5), 0.0]},
        "regions": {"yard": {"lo": [0.0, 0.0], "hi": [_r(store_w), YARD]}},
        "walls": [],
        "objects": [],
        "task": [],
    }
    walls = raw["walls"]
    store_door = float(rng.uniform(YARD + 0.3, height - DOOR - 0.3))
    walls += _split_wall("store_east", hall_x - WALL / 2, 0.0, height, store_door, DOOR)

    placements: dict[str, tuple[float, float, float]] = {}
    doors, y0, first = [], 0.0, 0
    for r, n in enumerate(groups):
        h, pitch = heights[r], pitches[r]
        lo_y, hi_y = y0 + (WALL if r else 0.0), y0 + h - WALL
        door = float(rng.uniform(lo_y + 0.3, hi_y - DOOR - 0.3))
        walls += _split_wall(f"room{r + 1}_west", rooms_x - WALL / 2, y0, y0 + h, door, DOOR)
        if r < rooms - 1:
            walls.append(_wall(f"room{r + 1}_north", (rooms_x + room_w / 2, y0 + h - WALL / 2), (room_w, WALL)))
        region_lo = (rooms_x + LANE, lo_y)
        raw["regions"][f"room{r + 1}"] = {"lo": [_r(region_lo[0]), _r(lo_y)], "hi": [_r(width), _r(hi_y)]}
        members = names[first : first + n]
        for i, name in enumerate(members):
            placements[name] = (_r(width - depth / 2), _r(lo_y + gap / 2 + (i + 0.5) * pitch), 0.0)
        ordered = bool(rng.random() < 0.5)
        raw["task"].append({"region": f"room{r + 1}", "objects": members, "ordered": ordered})
        doors.append((rooms_x - WALL / 2, door + DOOR / 2))
        y0 += h
        first += n

    for i, name in enumerate(names):
        col, row = divmod(i, per_column)
        x = 0.1 + col * column_w + sizes[i, 0] / 2
        y = YARD + 0.2 + row * store_pitch + sizes[i, 1] / 2
        raw["objects"].append({"name": name, "size": [*map(float, sizes[i]), 0.3], "pose": [_r(x), _r(y), 0.0]})

    parking, blocking = {}, []
    hall = [(hall_x + hall_w / 2, y) for y in np.arange(1.0, height - 0.9, 1.0)]  # a metre apart
    places = [("door", d) for d in doors] + [("hall", h) for h in hall]
    for j in range(min(crates, len(places))):
        kind, (x, y) = places.pop(int(rng.integers(len(places))))
        name = f"crate{j + 1}"
        if kind == "door":
            blocking.append(name)
        raw["objects"].append({"name": name, "size": [0.45, 0.45, 0.4], "pose": [_r(x), _r(y), 0.0]})
        parking[name] = (_r(0.35 + 0.7 * j), 0.35, 0.0)
    return raw, Witness(placements, parking, tuple(blocking), tightness)


def _r(x: float) -> float:
    return round(float(x), 3)


def _wall(name: str, centre: tuple[float, float], size: tuple[float, float]) -> dict[str, Any]:
    return {"name": name, "center": [_r(centre[0]), _r(centre[1])], "size": [_r(size[0]), _r(size[1]), 0.5]}


def _split_wall(name: str, x: float, lo: float, hi: float, door: float, width: float) -> list[dict[str, Any]]:
    """A north-south wall at `x` from `lo` to `hi` with a doorway of `width` from `door`."""
    out = []
    if door - lo > 1e-6:
        out.append(_wall(f"{name}_south", (x, (lo + door) / 2), (WALL, door - lo)))
    if hi - door - width > 1e-6:
        out.append(_wall(f"{name}_north", (x, (door + width + hi) / 2), (WALL, hi - door - width)))
    return out


def check(raw: dict[str, Any], witness: Witness) -> None:
    """Raise ValueError unless the witness holds: every placement inside its region and clear of walls,
    other placements and the lane in front of its column; every parking pose inside the yard, clear of
    the others."""
    from envs import spec as specs

    sp = specs.parse(raw)
    region_of = {o: g.region for g in sp.task for o in g.objects}
    boxes = []
    for name, pose in witness.placements.items():
        obj = sp.objects[sp.index(name)]
        region = sp.regions[region_of[name]]
        quad = specs.corners(np.asarray(pose[:2]), np.asarray(pose[2]), np.asarray(obj.size[:2]) / 2)
        if not region.contains(quad[None])[0]:
            raise ValueError(f"witness: {name} at {pose} leaves region {region.name}")
        boxes.append((name, quad))
    for name, pose in witness.parking.items():
        obj = sp.objects[sp.index(name)]
        quad = specs.corners(np.asarray(pose[:2]), np.asarray(pose[2]), np.asarray(obj.size[:2]) / 2)
        if not sp.regions["yard"].contains(quad[None])[0]:
            raise ValueError(f"witness: {name} parked at {pose} leaves the yard")
        boxes.append((name, quad))
    walls = [specs.corners(np.asarray(w.center), np.asarray(w.yaw), np.asarray(w.size[:2]) / 2) for w in sp.walls]
    for i, (a, qa) in enumerate(boxes):
        for b, qb in boxes[i + 1 :]:
            if specs.overlap(qa, qb):
                raise ValueError(f"witness: {a} and {b} overlap where the witness sets them down")
        if any(specs.overlap(qa, qw) for qw in walls):
            raise ValueError(f"witness: {a} overlaps a wall where the witness sets it down")
    for g in sp.task:
        region = sp.regions[g.region]
        lane = np.array(
            [
                [region.lo[0] - LANE + 0.05, region.lo[1]],
                [region.lo[0], region.lo[1]],
                [region.lo[0], region.hi[1]],
                [region.lo[0] - LANE + 0.05, region.hi[1]],
            ]
        )
        if any(specs.overlap(lane, qw) for qw in walls):
            raise ValueError(f"witness: the lane in front of {g.region} meets a wall")


def to_toml(raw: dict[str, Any]) -> str:
    """`raw` as TOML: scalars and lists first, then tables, then arrays of tables."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = [f"{k} = {value(v)}" for k, v in raw.items() if not isinstance(v, (dict, list)) or _scalars(v)]
    for k, v in raw.items():
        if isinstance(v, dict):
            nested = all(isinstance(x, dict) for x in v.values())
            for name, table in v.items() if nested else [(None, v)]:
                lines += ["", f"[{k}.{name}]" if nested else f"[{k}]"]
                lines += [f"{a} = {value(b)}" for a, b in table.items()]
    for k, v in raw.items():
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for table in v:
                lines += ["", f"[[{k}]]", *(f"{a} = {value(b)}" for a, b in table.items())]
    return "\n".join(lines) + "\n"


def _scalars(v: Any) -> bool:
    return isinstance(v, list) and not any(isinstance(x, dict) for x in v)


def write(seed: int, objects: int, out: str | Path) -> Witness:
    """Generate and write the spec to `out` (written whole through a temporary file), checked first."""
    raw, witness = generate(seed, objects)
    check(raw, witness)
    out = Path(out)
    header = (
        f"# Generated by `gtamp generate --seed {seed} --objects {objects}` (envs.generate): {objects} task "
        f"objects, {len(raw['task'])} key rooms, slots {witness.tightness}; a plan of {witness.operations} "
        "operations exists (the witness), moving the crates in doorways.\n"
    )
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(header + to_toml(raw))
    tmp.replace(out)
    return witness
