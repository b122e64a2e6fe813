"""Exact verdicts before the collision engine, in the plane and in height.

Every robot geom (base, gripper, carried box) and every obstacle (wall, object) is a box turned only about
the vertical, and the workspace's sides are vertical planes. Two such boxes overlap exactly when their
footprints — their rectangles in the x–y plane — overlap along each of the four separating axes of the
rectangles and their heights overlap; the least of those five overlaps is the pair's penetration depth,
what the engine measures (for vertical boxes the separating-axis test needs no other direction). So a
configuration's verdict — no penetration deeper than `tol` — is decided here, exactly, wherever every
pair is decided with margin `BAND`: `decide` returns clear, colliding or "ask the engine", and only the
few configurations with a pair within `BAND` of `tol` go to the engine (`envs.checks.checker` verdicts
through `checked`), so verdicts are the engine's. Pairs whose bounding circles are apart are settled
first; a disk that holds the whole robot settles most of them at once. A whole motion segment is
settled at once when a disk that holds the robot at every pose of it is apart from everything
(`swept_apart`).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs.checks import Configs
from envs.scene import Scene

__all__ = ["ASK", "BAND", "CLEAR", "HIT", "checked", "decide", "decide_alone", "footprints", "reach", "swept_apart"]

GAP = 1e-6  # metres two footprints must be apart to count as separated (`swept_apart`)
SLACK = 1e-9  # metres added to the robot's disk: rounding never lets it drop a pair the footprints keep
BAND = 1e-6  # metres within which a penetration depth is too near the engine's `tol` to call here
CLEAR, ASK, HIT = 0, 1, 2  # `decide`'s answers, each worse than the one before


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


def _overlap(ca, ya, ha, cb, yb, hb, xp=np) -> np.ndarray:
    """How far rectangles a and b (centres `[P, 2]`, yaws `[P]`, half sizes `[P, 2]`) overlap in the
    plane: the least overlap along their four axes (negative: apart by that much along one of them);
    `xp` NumPy, or `jax.numpy` inside a kernel."""
    dx, dy = cb[:, 0] - ca[:, 0], cb[:, 1] - ca[:, 1]
    ca_, sa_, cb_, sb_ = xp.cos(ya), xp.sin(ya), xp.cos(yb), xp.sin(yb)
    c, s = xp.abs(cb_ * ca_ + sb_ * sa_), xp.abs(sb_ * ca_ - cb_ * sa_)  # |cos|, |sin| of the angle between
    ax, ay, bx, by = ha[:, 0], ha[:, 1], hb[:, 0], hb[:, 1]
    return xp.minimum(
        xp.minimum(
            ax + bx * c + by * s - xp.abs(dx * ca_ + dy * sa_), ay + bx * s + by * c - xp.abs(dy * ca_ - dx * sa_)
        ),
        xp.minimum(
            bx + ax * c + ay * s - xp.abs(dx * cb_ + dy * sb_), by + ax * s + ay * c - xp.abs(dy * cb_ - dx * sb_)
        ),
    )


def _heights(scene: Scene, c: Configs) -> tuple[np.ndarray, np.ndarray]:
    """Height intervals `[B, 3, 2]` of the robot's geoms (base, gripper, carried box) and `[O, 2]` of the
    walls then the objects, as the scene builds them: all stand on the floor but the gripper, a slab
    of ±0.02 m about its height."""
    spec, b = scene.spec, len(c.robot)
    tall = np.array([o.size[2] for o in spec.objects], np.float64).reshape(-1)
    held = np.where(c.held >= 0, tall[np.maximum(c.held, 0)] if len(tall) else 0.0, 0.0)
    grip = c.robot[:, 5]
    robot = np.stack(
        [
            np.stack([np.zeros(b), np.full(b, spec.robot.height)], -1),
            np.stack([grip - 0.02, grip + 0.02], -1),
            np.stack([np.zeros(b), held], -1),
        ],
        1,
    )
    top = np.concatenate([np.array([w.size[2] for w in spec.walls], np.float64).reshape(-1), tall])
    return robot, np.stack([np.zeros_like(top), top], -1)


def _answer(depth: np.ndarray, tol: float) -> np.ndarray:
    """`CLEAR`, `ASK` or `HIT` of penetration depths against `tol`."""
    return np.where(depth > tol + BAND, HIT, np.where(depth >= tol - BAND, ASK, CLEAR)).astype(np.int8)


def _past_sides(scene: Scene, centres, yaws, halves, present) -> np.ndarray:
    """`[B]` how deep the robot's deepest corner reaches past the workspace's sides (negative: inside)."""
    (x0, y0), (x1, y1) = scene.spec.workspace.lo, scene.spec.workspace.hi
    signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])
    cos, sin = np.cos(yaws)[..., None], np.sin(yaws)[..., None]
    hx, hy = halves[..., None, 0] * signs[:, 0], halves[..., None, 1] * signs[:, 1]  # [B, 3, 4]
    px = centres[..., None, 0] + cos * hx - sin * hy
    py = centres[..., None, 1] + sin * hx + cos * hy
    past = np.maximum(np.maximum(x0 - px, px - x1), np.maximum(y0 - py, py - y1)).max(-1)  # [B, 3]
    return np.where(present, past, -np.inf).max(-1)


def _near_sides(scene: Scene, base: np.ndarray, disk: np.ndarray, margin: float) -> np.ndarray:
    """Rows whose robot disk comes within `margin` of a side: the only ones a side can reach."""
    (x0, y0), (x1, y1) = scene.spec.workspace.lo, scene.spec.workspace.hi
    return np.flatnonzero(
        (base[:, 0] - disk <= x0 + margin)
        | (base[:, 0] + disk >= x1 - margin)
        | (base[:, 1] - disk <= y0 + margin)
        | (base[:, 1] + disk >= y1 - margin)
    )


def _disk(centres: np.ndarray, halves: np.ndarray, present: np.ndarray) -> np.ndarray:
    """`[B]` the radius about the base's centre that holds every robot footprint."""
    far = np.linalg.norm(centres - centres[:, :1], axis=-1) + np.linalg.norm(halves, axis=-1)
    return np.where(present, far, 0.0).max(-1) + SLACK


def decide(scene: Scene, c: Configs, tol: float) -> np.ndarray:
    """`[B]` `CLEAR`, `HIT` or `ASK`: whether any robot geom penetrates a wall, an object on the floor or
    the workspace's sides deeper than `tol` (the gripper and `touch` excepted), decided exactly where no
    pair's depth lies within `BAND` of `tol` — those configurations are `ASK`, for the engine."""
    spec = scene.spec
    centres, yaws, halves, present = footprints(scene, c)
    half_norm = np.linalg.norm(halves, axis=-1)  # [B, 3]
    base, disk = centres[:, 0], _disk(centres, halves, present)
    out = np.full(len(base), CLEAR, np.int8)
    edge = _near_sides(scene, base, disk, tol + BAND)
    if len(edge):
        out[edge] = _answer(_past_sides(scene, centres[edge], yaws[edge], halves[edge], present[edge]), tol)
    oc, oy, sizes, on = _obstacles(scene, c)
    size_norm = np.linalg.norm(sizes, axis=-1)  # [O]
    reach_ = disk[:, None] + size_norm + tol + BAND
    d = base[:, None] - oc
    b, o = np.nonzero((d[..., 0] ** 2 + d[..., 1] ** 2 < reach_**2) & on)
    d = centres[b] - oc[b, o][:, None]  # [P, 3, 2]
    close = half_norm[b] + size_norm[o][:, None] + tol + BAND
    p, g = np.nonzero((d[..., 0] ** 2 + d[..., 1] ** 2 < close**2) & present[b])
    i, o = b[p], o[p]
    walls = len(spec.walls)
    keep = ~((g == 1) & (o >= walls) & (o - walls == c.touch[i]))  # the gripper may touch what it picks
    i, g, o = i[keep], g[keep], o[keep]
    if len(i):
        robot_z, obstacle_z = _heights(scene, c)
        rise = np.minimum(robot_z[i, g, 1], obstacle_z[o, 1]) - np.maximum(robot_z[i, g, 0], obstacle_z[o, 0])
        planar = _overlap(centres[i, g], yaws[i, g], halves[i, g], oc[i, o], oy[i, o], sizes[o])
        np.maximum.at(out, i, _answer(np.minimum(planar, rise), tol))
    return out


ALONE_CHUNK = 4096  # pose–box pairs per call of `_alone_kernel`: one compiled shape for every scene and search
ALONE_BAND = 1e-5  # `BAND` of the float32 kernel: it works in coordinates relative to each box, within 1e-6 m


def _overlap_turned(dx, dy, ca, sa, cb, sb, ha, hb, xp=np):
    """`_overlap` from cosines and sines instead of yaws: rectangles a and b at offset `(dx, dy)` = b − a."""
    c, s = xp.abs(cb * ca + sb * sa), xp.abs(sb * ca - cb * sa)  # |cos|, |sin| of the angle between
    ax, ay, bx, by = ha[..., 0], ha[..., 1], hb[..., 0], hb[..., 1]
    return xp.minimum(
        xp.minimum(ax + bx * c + by * s - xp.abs(dx * ca + dy * sa), ay + bx * s + by * c - xp.abs(dy * ca - dx * sa)),
        xp.minimum(bx + ax * c + ay * s - xp.abs(dx * cb + dy * sb), by + ax * s + ay * c - xp.abs(dy * cb - dx * sb)),
    )


@jax.jit
def _alone_kernel(rel, turn, box_turn, box_half, box_top, arm, carry, robot, tol) -> jax.Array:
    """`[C]` `CLEAR`, `ASK` or `HIT` of the robot at base poses (`rel [C, 2]` from each pair's box, heading
    `turn [C, 2]` as its cosine and sine) against one box each (`box_turn [C, 2]`, `box_half [C, 2]`,
    `box_top [C]`: a negative top is no box, +inf a side of the workspace through `rel`'s origin facing out
    along `box_turn`), the arm at `arm [C, 4]` (the cosine and sine of its yaw, extension, height) and
    carrying `carry [C, 7]` (x, y, cosine and sine of the yaw in the base frame, then the carried box's
    half length, half width and height; height 0: nothing carried), for a robot of `robot` (length,
    width, reach, height). The geoms are `footprints`' and `_heights`'; no trigonometry is left to do."""
    length, width, reach, height = robot[0], robot[1], robot[2], robot[3]
    c, s = turn[:, 0], turn[:, 1]
    gc, gs = c * arm[:, 0] - s * arm[:, 1], s * arm[:, 0] + c * arm[:, 1]  # the gripper's heading
    hc, hs = c * carry[:, 2] - s * carry[:, 3], s * carry[:, 2] + c * carry[:, 3]  # the carried box's
    along = arm[:, 2] - reach / 2
    grip = rel + jnp.stack([c * length / 2 + gc * along, s * length / 2 + gs * along], -1)
    held = rel + jnp.stack([c * carry[:, 0] - s * carry[:, 1], s * carry[:, 0] + c * carry[:, 1]], -1)
    centres = jnp.stack([rel, grip, held], 1)  # [C, 3, 2]
    cos, sin = jnp.stack([c, gc, hc], 1), jnp.stack([s, gs, hs], 1)  # [C, 3]
    fixed = jnp.stack([jnp.stack([length, width]) / 2, jnp.stack([reach / 2, 0.02])])
    halves = jnp.concatenate([jnp.broadcast_to(fixed, (len(c), 2, 2)), carry[:, None, 4:6]], 1)  # [C, 3, 2]
    bc, bs = box_turn[:, None, 0], box_turn[:, None, 1]
    planar = _overlap_turned(-centres[..., 0], -centres[..., 1], cos, sin, bc, bs, halves, box_half[:, None], jnp)
    low = jnp.stack([jnp.zeros_like(c), arm[:, 3] - 0.02, jnp.zeros_like(c)], 1)
    high = jnp.stack([jnp.full_like(c, height), arm[:, 3] + 0.02, carry[:, 6]], 1)
    rise = jnp.minimum(high, box_top[:, None]) - jnp.maximum(low, 0.0)
    past = (  # how far each geom's farthest corner is past a side
        centres[..., 0] * bc
        + centres[..., 1] * bs
        + halves[..., 0] * jnp.abs(cos * bc + sin * bs)
        + halves[..., 1] * jnp.abs(sin * bc - cos * bs)
    )
    side = jnp.isinf(box_top)[:, None]
    present = jnp.concatenate([jnp.ones((len(c), 2), bool), carry[:, 6:7] > 0], 1)
    depth = jnp.where(present, jnp.where(side, past, jnp.minimum(planar, rise)), -jnp.inf)
    answer = jnp.where(depth > tol + ALONE_BAND, HIT, jnp.where(depth >= tol - ALONE_BAND, ASK, CLEAR))
    return jnp.max(answer, axis=1).astype(jnp.int8)


def decide_alone(scene: Scene, c: Configs, obstacle: np.ndarray, pose: np.ndarray, tol: float) -> np.ndarray:
    """`decide` with each configuration among one obstacle only: object `obstacle[b]` standing at `pose
    [B, 3]`, every other object parked — or, where `obstacle[b]` is −1, the walls and the workspace's
    sides with every object parked (`c.objects` is not read): the roadmap's verdicts per obstacle
    (`envs.motion.Roadmap`'s `per_object`). Three pairs a configuration instead of one per object, in one
    compiled kernel (`_alone_kernel`) a chunk at a time."""
    spec, n = scene.spec, len(c.robot)
    (x0, y0), (x1, y1) = spec.workspace.lo, spec.workspace.hi
    # the walls, then the four sides as boxes of infinite top whose yaw faces out
    faces = [
        ((x0, (y0 + y1) / 2), np.pi, (0, 0, np.inf)),
        ((x1, (y0 + y1) / 2), 0.0, (0, 0, np.inf)),
        (((x0 + x1) / 2, y0), -np.pi / 2, (0, 0, np.inf)),
        (((x0 + x1) / 2, y1), np.pi / 2, (0, 0, np.inf)),
    ]
    fixed = [(w.center, w.yaw, (w.size[0], w.size[1], w.size[2])) for w in spec.walls] + faces
    fixed_centre = np.array([f[0] for f in fixed], np.float64)
    fixed_yaw = np.array([f[1] for f in fixed], np.float64)
    fixed_box = np.array([f[2] for f in fixed], np.float64)
    alone, walled = np.flatnonzero(obstacle >= 0), np.flatnonzero(obstacle < 0)
    sizes = np.array([o.size for o in spec.objects], np.float64).reshape(-1, 3)
    held = c.held >= 0
    carried = sizes[np.maximum(c.held, 0)] if len(sizes) else np.zeros((n, 3))
    w, f = np.nonzero(_fixed_near(scene, c, walled, fixed_centre, fixed_box))  # walls and sides within reach
    rows = np.concatenate([alone, walled[w]])
    centre = np.concatenate([pose[alone, :2], fixed_centre[f]])
    box_yaw = np.concatenate([pose[alone, 2], fixed_yaw[f]])
    box = np.concatenate([sizes[obstacle[alone]], fixed_box[f]])
    yaw = c.carry[:, 2]
    carry = np.concatenate(
        [c.carry[:, :2], np.cos(yaw)[:, None], np.sin(yaw)[:, None], carried[:, :2] / 2, carried[:, 2:]], -1
    )
    carry[~held, 4:] = 0.0
    arm = np.stack([np.cos(c.robot[:, 3]), np.sin(c.robot[:, 3]), c.robot[:, 4], c.robot[:, 5]], -1)
    turn = np.stack([np.cos(c.robot[:, 2]), np.sin(c.robot[:, 2])], -1)
    box_turn = np.stack([np.cos(box_yaw), np.sin(box_yaw)], -1)
    r = spec.robot
    robot = np.array([r.footprint[0], r.footprint[1], r.reach, r.height], np.float32)
    answers = np.zeros(len(rows), np.int8)
    buffers = [np.zeros((ALONE_CHUNK, k), np.float32) for k in (2, 2, 2, 2, 4, 7)]
    top = np.zeros(ALONE_CHUNK, np.float32)
    for at in range(0, len(rows), ALONE_CHUNK):
        part = rows[at : at + ALONE_CHUNK]
        m = len(part)
        b_rel, b_turn, b_box, b_half, b_arm, b_carry = buffers
        b_rel[:m] = c.robot[part, :2] - centre[at : at + m]  # relative to each box: float32 keeps 1e-6 m
        b_turn[:m], b_box[:m], b_half[:m] = turn[part], box_turn[at : at + m], box[at : at + m, :2] / 2
        top[:m], top[m:] = box[at : at + m, 2], -1.0  # padding: no box
        b_arm[:m], b_carry[:m] = arm[part], carry[part]
        kernel = _alone_kernel(b_rel, b_turn, b_box, b_half, top, b_arm, b_carry, robot, np.float32(tol))
        answers[at : at + m] = np.asarray(kernel)[:m]
    out = np.full(n, CLEAR, np.int8)
    out[alone] = answers[: len(alone)]
    np.maximum.at(out, walled[w], answers[len(alone) :])
    return out


def _fixed_near(scene: Scene, c: Configs, rows: np.ndarray, centre: np.ndarray, box: np.ndarray) -> np.ndarray:
    """`[len(rows), F]` which walls and sides (centres `[F, 2]`, sizes `box [F, 3]`, an infinite top for a
    side) configurations `rows` of `c` can reach: a wall within the robot's disk of its bounding circle,
    a side within the disk of its line."""
    if not len(rows):
        return np.zeros((0, len(centre)), bool)
    centres, _, halves, present = footprints(scene, Configs(*(f[rows] for f in c)))
    disk = _disk(centres, halves, present) + BAND + 1e-3  # + a millimetre: the engine's `tol` and more
    base = centres[:, 0]
    side = np.isinf(box[:, 2])
    wall = (
        np.linalg.norm(base[:, None] - centre[None], axis=-1) < disk[:, None] + np.linalg.norm(box[:, :2], axis=-1) / 2
    )
    (x0, y0), (x1, y1) = scene.spec.workspace.lo, scene.spec.workspace.hi
    gaps = np.stack([base[:, 0] - x0, x1 - base[:, 0], base[:, 1] - y0, y1 - base[:, 1]], -1)  # the sides' order
    wall[:, side] = gaps < disk[:, None]
    return wall


def checked(scene: Scene, check: Callable[[Configs], np.ndarray], c: Configs, tol: float) -> np.ndarray:
    """`[B]` the engine's verdicts on `c` (True: collision-free), asking `check` only about the
    configurations `decide` leaves open."""
    code = decide(scene, c, tol)
    ok = code == CLEAR
    ask = np.flatnonzero(code == ASK)
    if len(ask):
        ok[ask] = check(Configs(*(f[ask] for f in c)))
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
