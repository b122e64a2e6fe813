"""An exact shortcut before the collision engine: separation of footprints in the plane.

Every robot geom (base, gripper, carried box) and every obstacle (wall, object) is a box standing on
the floor or above it, so if a robot geom's footprint — its rectangle in the x–y plane — is apart from
an obstacle's footprint, the two boxes are apart in 3-D whatever their heights. A configuration whose
every pair is apart is collision-free, and the engine need not see it; the rest (footprints that
overlap, a gripper that may pass over a box) go to the engine, so verdicts are unchanged. Separation is
decided exactly by the separating-axis test on rectangles (four axes a pair); the workspace's sides
are half-planes. A whole motion segment is settled at once when a disk that holds the robot at every
pose of it is apart from everything (`swept_apart`).
"""

from __future__ import annotations

import numpy as np

from envs.checks import Configs
from envs.scene import Scene

__all__ = ["footprints", "reach", "separated", "swept_apart"]

GAP = 1e-6  # metres two footprints must be apart to count as separated
SLACK = 1e-9  # metres added to the robot's disk: rounding never lets it drop a pair the footprints keep


def _rot(yaw: np.ndarray) -> np.ndarray:
    """Rotation matrices `[..., 2, 2]`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def footprints(scene: Scene, c: Configs) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The robot's three footprints per configuration: centres `[B, 3, 2]`, yaws `[B, 3]`, half sizes
    `[B, 3, 2]`, and which are present `[B, 3]` (no carried box when nothing is held)."""
    r = scene.spec.robot
    b = len(c.robot)
    x, yaw, arm_yaw, ext = c.robot[:, :2], c.robot[:, 2], c.robot[:, 3], c.robot[:, 4]
    base_rot = _rot(yaw)
    arm = x + base_rot[..., 0] * (r.footprint[0] / 2)  # the gripper's hinge, mid front edge
    grip_yaw = yaw + arm_yaw
    grip = arm + _rot(grip_yaw)[..., 0] * (ext - r.reach / 2)[:, None]
    held = c.held >= 0
    half_obj = np.array([o.size[:2] for o in scene.spec.objects], np.float64).reshape(-1, 2) / 2
    carry = x + np.einsum("bij,bj->bi", base_rot, c.carry[:, :2])
    centres = np.stack([x, grip, carry], 1)
    yaws = np.stack([yaw, grip_yaw, yaw + c.carry[:, 2]], 1)
    halves = np.stack(
        [
            np.broadcast_to(np.array(r.footprint) / 2, (b, 2)),
            np.broadcast_to([r.reach / 2, 0.02], (b, 2)),
            half_obj[np.maximum(c.held, 0)] if len(half_obj) else np.zeros((b, 2)),
        ],
        1,
    )
    present = np.stack([np.ones(b, bool), np.ones(b, bool), held], 1)
    return centres, yaws, halves, present


def _obstacles(scene: Scene, c: Configs) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walls then objects: centres `[B, O, 2]`, yaws `[B, O]`, half sizes `[O, 2]`, and which stand on the
    floor `[B, O]` (the held object's body is parked below it)."""
    spec, b = scene.spec, len(c.robot)
    walls, n = spec.walls, len(spec.objects)
    oc = np.concatenate(
        [np.broadcast_to(np.array([w.center for w in walls]).reshape(-1, 2), (b, len(walls), 2)), c.objects[..., :2]], 1
    )
    oy = np.concatenate([np.broadcast_to(np.array([w.yaw for w in walls]), (b, len(walls))), c.objects[..., 2]], 1)
    sizes = np.array([w.size[:2] for w in walls] + [o.size[:2] for o in spec.objects], np.float64).reshape(-1, 2) / 2
    on = np.concatenate([np.ones((b, len(walls)), bool), c.held[:, None] != np.arange(n)], 1)
    return oc, oy, sizes, on


def _apart(ca, ya, ha, cb, yb, hb) -> np.ndarray:
    """Whether rectangles a and b (centres `[P, 2]`, yaws `[P]`, half sizes `[P, 2]`) are separated
    along one of their four axes."""
    dx, dy = cb[:, 0] - ca[:, 0], cb[:, 1] - ca[:, 1]
    ca_, sa_, cb_, sb_ = np.cos(ya), np.sin(ya), np.cos(yb), np.sin(yb)
    c, s = np.abs(cb_ * ca_ + sb_ * sa_), np.abs(sb_ * ca_ - cb_ * sa_)  # |cos|, |sin| of the angle between
    ax, ay, bx, by = ha[:, 0], ha[:, 1], hb[:, 0], hb[:, 1]
    return (
        (np.abs(dx * ca_ + dy * sa_) > ax + bx * c + by * s + GAP)
        | (np.abs(dy * ca_ - dx * sa_) > ay + bx * s + by * c + GAP)
        | (np.abs(dx * cb_ + dy * sb_) > bx + ax * c + ay * s + GAP)
        | (np.abs(dy * cb_ - dx * sb_) > by + ax * s + ay * c + GAP)
    )


def separated(scene: Scene, c: Configs) -> np.ndarray:
    """`[B]` bool: every robot footprint is apart from every wall, every object on the floor and the
    workspace's sides — such a configuration is collision-free. The disk about the base that holds the
    whole robot settles most pairs at once (far from a side, far from an obstacle's bounding circle);
    each footprint's bounding circle and then the separating-axis test decide the rest, exactly as if
    every pair had gone through them."""
    spec = scene.spec
    centres, yaws, halves, present = footprints(scene, c)
    half_norm = np.linalg.norm(halves, axis=-1)  # [B, 3]
    base = centres[:, 0]
    disk = np.where(present, np.linalg.norm(centres - base[:, None], axis=-1) + half_norm, 0.0).max(-1) + SLACK
    (x0, y0), (x1, y1) = spec.workspace.lo, spec.workspace.hi
    ok = np.ones(len(base), bool)
    edge = np.flatnonzero(
        (base[:, 0] - disk <= x0 + GAP)
        | (base[:, 0] + disk >= x1 - GAP)
        | (base[:, 1] - disk <= y0 + GAP)
        | (base[:, 1] + disk >= y1 - GAP)
    )
    if len(edge):
        signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])
        cos, sin = np.cos(yaws[edge])[..., None], np.sin(yaws[edge])[..., None]
        hx, hy = halves[edge][..., None, 0] * signs[:, 0], halves[edge][..., None, 1] * signs[:, 1]  # [E, 3, 4]
        cx, cy = centres[edge][..., None, 0], centres[edge][..., None, 1]
        px, py = cx + cos * hx - sin * hy, cy + sin * hx + cos * hy
        inside = ((px > x0 + GAP) & (px < x1 - GAP) & (py > y0 + GAP) & (py < y1 - GAP)).all(-1)
        ok[edge] = (inside | ~present[edge]).all(-1)
    oc, oy, sizes, on = _obstacles(scene, c)
    size_norm = np.linalg.norm(sizes, axis=-1)  # [O]
    d = base[:, None] - oc
    b, o = np.nonzero((d[..., 0] ** 2 + d[..., 1] ** 2 < (disk[:, None] + size_norm + GAP) ** 2) & on)
    d = centres[b] - oc[b, o][:, None]  # [P, 3, 2]
    reach = half_norm[b] + size_norm[o][:, None] + GAP
    p, g = np.nonzero((d[..., 0] ** 2 + d[..., 1] ** 2 < reach**2) & present[b])
    i, o = b[p], o[p]
    touching = ~_apart(centres[i, g], yaws[i, g], halves[i, g], oc[i, o], oy[i, o], sizes[o])
    ok[i[touching]] = False
    return ok


def reach(scene: Scene, c: Configs) -> np.ndarray:
    """`[B]` the radius about the base's centre that holds the whole robot and what it carries, whatever
    the base pose."""
    centres, _, halves, present = footprints(scene, c)
    far = np.linalg.norm(centres - centres[:, :1], axis=-1) + np.linalg.norm(halves, axis=-1)
    return np.where(present, far, 0.0).max(-1)


def swept_apart(scene: Scene, centres: np.ndarray, radii: np.ndarray, c: Configs) -> np.ndarray:
    """`[B]` bool: the disk of `radii[b]` about `centres[b]` lies inside the workspace and apart from every
    wall and every object of `c[b]` on the floor (the held one is parked)."""
    spec = scene.spec
    (x0, y0), (x1, y1) = spec.workspace.lo, spec.workspace.hi
    r = radii + GAP
    ok = (centres[:, 0] - r > x0) & (centres[:, 0] + r < x1) & (centres[:, 1] - r > y0) & (centres[:, 1] + r < y1)
    oc, oy, sizes, on = _obstacles(scene, c)
    d = centres[:, None] - oc
    cos, sin = np.cos(oy), np.sin(oy)
    local = np.stack([np.abs(d[..., 0] * cos + d[..., 1] * sin), np.abs(d[..., 1] * cos - d[..., 0] * sin)], -1)
    gap = np.linalg.norm(np.maximum(local - sizes, 0.0), axis=-1)  # the disk centre's distance to each footprint
    return ok & ((gap > r[:, None]) | ~on).all(-1)
