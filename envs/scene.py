"""The MuJoCo scene of a G-TAMP spec, built with `mujoco.MjSpec`: the one source of geometry for native
MuJoCo and MJX.

Floor, the workspace's sides as inward-facing planes, the spec's walls, one free body per object and the robot:
a base on x/y slides and a yaw hinge with a box footprint, a telescoping gripper (a box of length `reach`
on a yaw hinge, an extension slide and a height slide at the middle of the base's front edge, retracted
inside the base), and a `carry` box fixed to the base that stands in for the held object (its size and
pose are set per check; the held object's own body is parked below the floor meanwhile).

Only robot geoms (contype 1) collide, with walls and objects (conaffinity 1): a check moves the robot
and what it carries among objects that are already valid, so object–object, object–wall and
static–static pairs are never computed.
"""

# pyright: reportAttributeAccessIssue=false
# (MuJoCo's compiled bindings ship no type stubs, so its enums and classes look unknown to the checker.)
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from envs.spec import Spec

__all__ = ["PARK_Z", "Scene", "build", "free_carry", "yaw_quat"]

PARK_Z = -20.0  # where parked bodies and the empty carry box wait, far from everything


def yaw_quat(yaw: np.ndarray | float) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternions of rotations by `yaw` about z: `[..., 4]`."""
    yaw = np.asarray(yaw, np.float64)
    z = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), z, z, np.sin(yaw / 2)], -1)


@dataclasses.dataclass
class Scene:
    """A compiled scene and the indices the checks need."""

    spec: Spec
    model: mujoco.MjModel
    xml: str
    base_geom: int
    gripper_geom: int
    carry_geom: int
    wall_geoms: np.ndarray  # [W]
    object_geoms: np.ndarray  # [N]
    robot_qpos: np.ndarray  # [6] qpos addresses of x, y, yaw, arm yaw, arm extension, arm height
    object_qpos: np.ndarray  # [N] start of each object's 7 free-joint qpos

    @property
    def num_objects(self) -> int:
        return len(self.object_geoms)

    @property
    def robot_geoms(self) -> np.ndarray:
        return np.array([self.base_geom, self.gripper_geom, self.carry_geom])

    @property
    def obstacle_geoms(self) -> np.ndarray:
        """What robot geoms are checked against: walls, then objects."""
        return np.concatenate([self.wall_geoms, self.object_geoms])


def _bounds(spec: Spec) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float, float], float]]:
    """The workspace's four sides as planes facing inwards: (name, point, quaternion, half length)."""
    (x0, y0), (x1, y1) = spec.workspace.lo, spec.workspace.hi
    c, h = np.cos(np.pi / 4), spec.wall_height / 2
    return [
        ("bound_south", ((x0 + x1) / 2, y0, h), (c, -c, 0, 0), (x1 - x0) / 2),
        ("bound_north", ((x0 + x1) / 2, y1, h), (c, c, 0, 0), (x1 - x0) / 2),
        ("bound_west", (x0, (y0 + y1) / 2, h), (c, 0, c, 0), (y1 - y0) / 2),
        ("bound_east", (x1, (y0 + y1) / 2, h), (c, 0, -c, 0), (y1 - y0) / 2),
    ]


def free_carry(model: mujoco.MjModel) -> mujoco.MjModel:
    """Make kinematics read the carry box's own pose, which changes per check, in any model compiled
    from the scene (the compiler marks it as sharing the base's frame)."""
    model.geom_sameframe[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "robot:carry")] = 0
    return model


def build(spec: Spec) -> Scene:
    """Compile the scene of `spec`."""
    s = mujoco.MjSpec()
    s.modelname = spec.name
    s.option.timestep = 0.005
    world = s.worldbody
    (x0, y0), (x1, y1) = spec.workspace.lo, spec.workspace.hi
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[(x1 - x0) / 2 + 1, (y1 - y0) / 2 + 1, 0.1],
        pos=[(x0 + x1) / 2, (y0 + y1) / 2, 0],
        contype=0,
        conaffinity=0,
        rgba=[0.85, 0.85, 0.8, 1],
    )
    for name, point, quat, half in _bounds(spec):  # planes: cheap to collide, and all beyond them is outside
        world.add_geom(
            name=f"wall:{name}",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[half, spec.wall_height / 2, 0.1],
            pos=point,
            quat=quat,
            contype=0,
            conaffinity=1,
            rgba=[0.4, 0.4, 0.45, 0.3],
        )
    for wall in spec.walls:
        (cx, cy), (sx, sy, sz), yaw, name = wall.center, wall.size, wall.yaw, wall.name
        world.add_geom(
            name=f"wall:{name}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[sx / 2, sy / 2, sz / 2],
            pos=[cx, cy, sz / 2],
            quat=yaw_quat(yaw),
            contype=0,
            conaffinity=1,
            rgba=[0.4, 0.4, 0.45, 1],
        )
    for o in spec.objects:
        body = world.add_body(
            name=f"object:{o.name}", pos=[o.pose[0], o.pose[1], o.size[2] / 2], quat=yaw_quat(o.pose[2])
        )
        body.add_freejoint(name=f"object:{o.name}")
        body.add_geom(
            name=f"object:{o.name}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[v / 2 for v in o.size],
            contype=0,
            conaffinity=1,
            mass=1.0,
            rgba=[0.8, 0.5, 0.2, 1],
        )

    r = spec.robot
    length, width = r.footprint
    base = world.add_body(name="robot")
    slide, hinge = mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE
    base.add_joint(name="robot_x", type=slide, axis=[1, 0, 0])
    base.add_joint(name="robot_y", type=slide, axis=[0, 1, 0])
    base.add_joint(name="robot_yaw", type=hinge, axis=[0, 0, 1])
    base.add_geom(
        name="robot:base",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[length / 2, width / 2, r.height / 2],
        pos=[0, 0, r.height / 2],
        contype=1,
        conaffinity=0,
        mass=10.0,
        rgba=[0.2, 0.4, 0.8, 1],
    )
    base.add_geom(
        name="robot:carry",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.01, 0.01, 0.01],
        pos=[0, 0, PARK_Z],
        contype=1,
        conaffinity=0,
        mass=0.01,
        rgba=[0.8, 0.5, 0.2, 0.6],
    )
    arm = base.add_body(name="robot:arm", pos=[length / 2, 0, 0])
    arm.add_joint(name="arm_yaw", type=hinge, axis=[0, 0, 1])
    arm.add_joint(name="arm_extension", type=slide, axis=[1, 0, 0])
    arm.add_joint(name="arm_height", type=slide, axis=[0, 0, 1])
    arm.add_geom(
        name="robot:gripper",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[r.reach / 2, 0.02, 0.02],
        pos=[-r.reach / 2, 0, 0],
        contype=1,
        conaffinity=0,
        mass=0.5,
        rgba=[0.1, 0.1, 0.1, 1],
    )
    model = s.compile()

    def geom(n):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)

    free_carry(model)

    def joint(n):
        return model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]

    return Scene(
        spec=spec,
        model=model,
        xml=s.to_xml(),
        base_geom=geom("robot:base"),
        gripper_geom=geom("robot:gripper"),
        carry_geom=geom("robot:carry"),
        wall_geoms=np.array(
            [geom(f"wall:{w[0]}") for w in _bounds(spec)] + [geom(f"wall:{w.name}") for w in spec.walls]
        ),
        object_geoms=np.array([geom(f"object:{o.name}") for o in spec.objects]),
        robot_qpos=np.array(
            [joint(n) for n in ("robot_x", "robot_y", "robot_yaw", "arm_yaw", "arm_extension", "arm_height")]
        ),
        object_qpos=np.array([joint(f"object:{o.name}") for o in spec.objects]),
    )
