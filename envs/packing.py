"""Conveyor-belt packing (the VOOT paper's packing domain) on the MuJoCo world.

Boxes arrive one at a time at the end of a conveyor; the robot picks each with a fixed grasp and places
it into the loading room, whose west side is open. A tree node places `per_node` boxes (k-place: a 3k-D
κ of (x, y, yaw) per box). A box placed earns exp(−`decay` · the length of its pick and place motions);
a placement that leaves no room (or no way in) for a later box shows up as an infeasible κ later.
Success: every box placed. Boxes not yet arrived wait outside the workspace, out of every check.
"""
from __future__ import annotations

import dataclasses

import math

import numpy as np

from envs.gtamp import GTAMP, Rewards
from envs.operators import Operator, World
from envs.spec import Goal, Object, Region, Robot, Spec, Wall

__all__ = ["ARRIVAL", "Packing", "packing_spec"]

ARRIVAL = (1.0, 2.0, 0.0)  # where each box comes off the conveyor
PICK = (0.0, 0.5, 0.5, 0.2, 0.0, 0.0)  # the fixed grasp: the base east of the box, facing it


def packing_spec(num_big: int = 2, num_small: int = 18, big=(0.6, 0.4, 0.3), small=(0.3, 0.3, 0.3),
                 room=((4.2, 0.6), (6.6, 3.4))) -> Spec:
    """The packing scene: a 7 × 4 m floor, the conveyor's end at `ARRIVAL`, and the loading `room`
    walled on its north, east and south sides."""
    (x0, y0), (x1, y1) = room
    t, h = 0.1, 0.5
    walls = (Wall("room_north", ((x0 + x1) / 2, y1 + t / 2), (x1 - x0 + 2 * t, t, h)),
             Wall("room_south", ((x0 + x1) / 2, y0 - t / 2), (x1 - x0 + 2 * t, t, h)),
             Wall("room_east", (x1 + t / 2, (y0 + y1) / 2), (t, y1 - y0, h)))
    sizes = [big] * num_big + [small] * num_small
    objects = tuple(Object(f"box{i}", tuple(map(float, size)), (100.0 + 2.0 * i, 0.0, 0.0)) for i, size in enumerate(sizes))
    regions = {"room": Region("room", (x0, y0), (x1, y1))}
    return Spec(name="packing", workspace=Region("workspace", (0.0, 0.0), (7.0, 4.0)), regions=regions,
                task=(Goal("room", tuple(o.name for o in objects), True),), connecting=(), objects=objects,
                walls=walls, robot=Robot(start=(1.6, 2.0, math.pi)))


class Packing(GTAMP):
    """`Packing(num_big=2, num_small=18, per_node=3, decay=0.1, engine="mujoco")`: boxes in arrival
    order, `per_node` to a node. `instance` > 0 draws every box's length and width within ±15% of the
    reference's (seeded), so that instances to learn on and to test on differ."""

    def __init__(self, num_big: int = 2, num_small: int = 18, per_node: int = 3, decay: float = 0.1,
                 engine: str = "mujoco", instance: int = 0, **options):
        if per_node < 1:
            raise ValueError(f"per_node must be >= 1, got {per_node}")
        if decay < 0:
            raise ValueError(f"decay must be >= 0, got {decay}")
        spec = packing_spec(num_big, num_small)
        if instance:
            rng = np.random.default_rng(instance)
            spec = dataclasses.replace(spec, objects=tuple(dataclasses.replace(
                o, size=tuple(float(v) for v in np.round(np.asarray(o.size) * np.r_[rng.uniform(0.85, 1.15, 2), 1.0], 3)))
                for o in spec.objects))
        n = len(spec.objects)
        skeleton = [Operator("kplace", tuple(range(i, min(i + per_node, n))), "room") for i in range(0, n, per_node)]
        self.decay = float(decay)
        super().__init__(spec, engine=engine, skeleton=skeleton, pick_kappa=PICK, rewards=Rewards(), **options)

    def arrive(self, s: World, obj: np.ndarray) -> World:
        """Box `obj[b]` comes off the conveyor (boxes already placed or held stay where they are)."""
        rows = np.arange(len(obj))
        waiting = ~s.placed[rows, obj] & (s.held != obj)
        objects = s.objects.copy()
        objects[rows[waiting], obj[waiting]] = ARRIVAL
        return s._replace(objects=objects)

    def score(self, steps, before: World, after: World) -> np.ndarray:
        """exp(−decay · (pick + place motion)) per box placed."""
        total = 0.0
        for (_, _, _, pick_len), (_, _, placed, place_len) in zip(steps[::2], steps[1::2]):
            total = total + placed * np.exp(-self.decay * (pick_len + place_len))
        return total

    def num_placed(self, s: World) -> np.ndarray:
        """Boxes in the room `[B]`."""
        return s.placed.sum(-1)
