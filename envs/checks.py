"""Collision verdicts for batches of robot configurations: one seam, two engines.

A configuration is the robot (base x, y, yaw; gripper yaw, extension, height), every object's floor
pose, what the robot carries (an object index, its pose in the base frame) and which object the gripper
may touch (the one being picked). The carried object's body is parked below the floor and the base's
`carry` box takes its size and pose, so every check is "robot geoms against walls and objects".

- `mujoco`: native MuJoCo through `mujoco.batch.Batch` (C threads, the GIL released), contacts and
  constraints disabled, signed distances from one geom-distance sensor per (robot geom, obstacle) pair.
- `mjx`: `jit(vmap(kinematics + collision))` over `mjx.Model`/`mjx.Data`, the carry box's size and pose
  written into the model per element, penetration read from the contacts after MJX's bounding-sphere
  broad phase (`broadphase` nearest pairs, exact by a fallback); batch sizes padded to powers
  of two (at least `min_batch`) so that recompiles are rare, and compiled kernels kept in JAX's
  persistent cache (`cache_dir`: a folder, "" for `gtamp_jax.compiles.cache_dir`'s, None: off) so that later
  processes skip XLA.

Both answer `feasible[b]`: no penetration deeper than `tol` (metres) outside the allowed pair.

`settle(configs, obj, steps)` runs physics instead (both engines): the scene's variant in which objects,
walls and the floor collide and the robot takes no part, `steps` MuJoCo steps from rest, and returns
how far each configuration's object `obj[b]` moved — a placed object that slides or is pushed is unstable.
"""

# pyright: reportAttributeAccessIssue=false
# (MuJoCo's compiled bindings ship no type stubs, so its enums and classes look unknown to the checker.)
from __future__ import annotations

import os
import time
from typing import NamedTuple

import mujoco
import mujoco.batch
import numpy as np

from envs.scene import PARK_Z, Scene, free_carry, yaw_quat
from gtamp_jax import compiles
from gtamp_jax.evaluate import bucket, pad

__all__ = ["Configs", "MJXChecker", "NativeChecker", "TOL", "checker", "configs", "physics_model"]

TOL = 1e-3  # penetration (m) below which surfaces count as touching, not colliding


class Configs(NamedTuple):
    """A batch of configurations to check (NumPy, leading axis B)."""

    robot: np.ndarray  # [B, 6] base x, y, yaw, gripper yaw, extension, height
    objects: np.ndarray  # [B, N, 3] object x, y, yaw on the floor
    held: np.ndarray  # [B] int, -1 when nothing is carried
    carry: np.ndarray  # [B, 3] the held object's x, y, yaw in the base frame
    touch: np.ndarray  # [B] int, the object the gripper may touch (-1: none)


def configs(
    robot: np.ndarray,
    objects: np.ndarray,
    held: np.ndarray | None = None,
    carry: np.ndarray | None = None,
    touch: np.ndarray | None = None,
) -> Configs:
    robot = np.asarray(robot, np.float64)
    b = robot.shape[0]

    def fill(v, shape):
        return np.full(shape, -1, np.int64) if v is None else np.asarray(v)

    return Configs(
        robot,
        np.asarray(objects, np.float64),
        fill(held, (b,)).astype(np.int64),
        np.zeros((b, 3)) if carry is None else np.asarray(carry, np.float64),
        fill(touch, (b,)).astype(np.int64),
    )


class _Layout:
    """Configurations → qpos rows and carry-box fields, shared by both engines."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.half = np.array([o.size for o in scene.spec.objects], np.float64) / 2  # [N, 3]
        self.qpos0 = scene.model.qpos0.copy()

    def qpos(self, c: Configs) -> np.ndarray:
        s, b = self.scene, c.robot.shape[0]
        q = np.repeat(self.qpos0[None], b, axis=0)
        q[:, s.robot_qpos] = c.robot
        n = s.num_objects
        cols = s.object_qpos[:, None] + np.arange(7)[None]  # [N, 7]
        z = np.broadcast_to(self.half[:, 2], (b, n)).copy()
        rows = np.arange(b)
        held = c.held >= 0
        z[rows[held], c.held[held]] = PARK_Z
        q[:, cols] = np.concatenate([c.objects[..., :2], z[..., None], yaw_quat(c.objects[..., 2])], -1)
        return q

    def carry(self, c: Configs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The carry box's half size, position and quaternion in the base frame: `[B, 3], [B, 3], [B, 4]`."""
        held = c.held >= 0
        half = np.where(held[:, None], self.half[np.maximum(c.held, 0)], 0.01)
        pos = np.concatenate([c.carry[:, :2], half[:, 2:]], -1)
        pos[~held] = (0, 0, PARK_Z)
        return half, pos, yaw_quat(np.where(held, c.carry[:, 2], 0.0))


def physics_model(scene: Scene) -> mujoco.MjModel:
    """The scene with contacts among floor, walls and objects (the robot out of play, weightless)."""
    s = mujoco.MjSpec.from_string(scene.xml)
    for g in s.geoms:
        solid = g.name == "floor" or g.name.startswith("wall:") or g.name.startswith("object:")
        g.contype, g.conaffinity = (2, 2) if solid else (0, 0)
    for body in s.bodies:
        if body.name.startswith("robot"):
            body.gravcomp = 1.0
    s.option.solver = mujoco.mjtSolver.mjSOL_CG  # MJX's Newton solver can hang under vmap on the CPU
    return free_carry(s.compile())


def _moved(before: np.ndarray, after: np.ndarray, scene: Scene, obj: np.ndarray) -> np.ndarray:
    cols = scene.object_qpos[obj][:, None] + np.arange(3)[None]
    rows = np.arange(len(obj))[:, None]
    return np.linalg.norm(after[rows, cols] - before[rows, cols], axis=-1)


class NativeChecker:
    """Native MuJoCo on `nthread` threads (0: all cores)."""

    name = "mujoco"

    def __init__(self, scene: Scene, nthread: int = 0, tol: float = TOL):
        self.scene, self.tol, self.layout = scene, tol, _Layout(scene)
        self.nthread = nthread or os.cpu_count() or 1
        s = mujoco.MjSpec.from_string(scene.xml)
        s.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        names = (
            [scene.model.geom(g).name for g in scene.robot_geoms],
            [scene.model.geom(g).name for g in scene.obstacle_geoms],
        )
        for a in names[0]:
            for o in names[1]:
                sensor = s.add_sensor(
                    type=mujoco.mjtSensor.mjSENS_GEOMDIST,
                    objtype=mujoco.mjtObj.mjOBJ_GEOM,
                    objname=a,
                    reftype=mujoco.mjtObj.mjOBJ_GEOM,
                    refname=o,
                )
                sensor.cutoff = 0.01
        self.model = free_carry(s.compile())
        self.shape = (len(names[0]), len(names[1]))
        self._batches: dict[int, tuple] = {}
        self.physics, self._physics = physics_model(scene), {}
        self.compile_s = 0.0

    def _batch(self, size: int):
        if size not in self._batches:
            batch = mujoco.batch.Batch(self.model, nsim=size, nthread=self.nthread)
            fields = [batch.expand(f) for f in ("geom_size", "geom_pos", "geom_quat", "geom_rbound", "geom_aabb")]
            self._batches[size] = (batch, batch.bind("qpos"), batch.bind("sensordata"), fields)
        return self._batches[size]

    def distances(self, c: Configs) -> np.ndarray:
        """Signed distances `[B, 3, W + N]` of (base, gripper, carry) to every wall and object (capped at 1 cm)."""
        b = c.robot.shape[0]
        batch, qpos, sensordata, (size, pos, quat, rbound, aabb) = self._batch(bucket(b, 16))
        g = self.scene.carry_geom
        half, cpos, cquat = self.layout.carry(c)
        qpos[:b] = self.layout.qpos(c)
        size[:b, g], pos[:b, g], quat[:b, g] = half, cpos, cquat
        rbound[:b, g] = np.linalg.norm(half, axis=-1)
        aabb[:b, g] = np.concatenate([np.zeros_like(half), half], -1)
        batch.forward(np.arange(b), stage=int(mujoco.mjtStage.mjSTAGE_POS))
        return sensordata[:b].reshape(b, *self.shape).copy()

    def __call__(self, c: Configs) -> np.ndarray:
        return _verdict(self.scene, self.distances(c), c.touch, self.tol)

    def settle(self, c: Configs, obj: np.ndarray, steps: int) -> np.ndarray:
        """How far (m) object `obj[b]` moves in `steps` physics steps from configuration `c[b]`."""
        b = c.robot.shape[0]
        size = bucket(b, 16)
        if size not in self._physics:
            batch = mujoco.batch.Batch(self.physics, nsim=size, nthread=self.nthread)
            self._physics[size] = (batch, batch.bind("qpos"), batch.bind("qvel"))
        batch, qpos, qvel = self._physics[size]
        start = self.layout.qpos(c)
        qpos[:b], qvel[:b] = start, 0.0
        batch.step(np.arange(b), nstep=steps)
        return _moved(start, qpos[:b].copy(), self.scene, obj)


def _verdict(scene: Scene, dist: np.ndarray, touch: np.ndarray, tol: float) -> np.ndarray:
    """Feasible where no robot geom penetrates an obstacle deeper than `tol`, the gripper–`touch` pair aside."""
    dist = dist.copy()
    rows = np.flatnonzero(touch >= 0)
    dist[rows, 1, len(scene.wall_geoms) + touch[rows]] = np.inf
    return dist.min(axis=(1, 2)) >= -tol


class MJXChecker:
    """MJX kinematics and collision, `jit(vmap)` over the batch."""

    name = "mjx"

    def __init__(
        self,
        scene: Scene,
        tol: float = TOL,
        min_batch: int = 64,
        broadphase: int = 7,
        cache_dir: str | None = "",
    ):
        import jax
        import jax.numpy as jnp
        from mujoco import mjx

        self.scene, self.tol, self.layout, self.min_batch = scene, tol, _Layout(scene), min_batch
        if cache_dir is not None and not jax.config.jax_compilation_cache_dir:
            compiles.use_persistent_cache(cache_dir)
        g = scene.carry_geom
        robot = np.asarray(scene.robot_geoms)
        obstacles = np.asarray(scene.obstacle_geoms)
        boxes = [o for o in obstacles if scene.model.geom_type[o] != mujoco.mjtGeom.mjGEOM_PLANE]
        pairs = np.array([(r, o) for r in robot for o in boxes])  # the box–box pairs MJX's cull ranks
        self.broadphase = broadphase if 0 < broadphase < len(pairs) else 0

        def compiled(max_pairs: int):
            spec = mujoco.MjSpec.from_string(scene.xml)
            if max_pairs:
                spec.add_numeric(name="max_geom_pairs", data=[max_pairs])
            model = free_carry(spec.compile())
            model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
            mx = mjx.put_model(model)
            data = mjx.make_data(mx)

            def one(qpos, half, pos, quat):
                m = mx.replace(
                    geom_size=mx.geom_size.at[g].set(half),
                    geom_pos=mx.geom_pos.at[g].set(pos),
                    geom_quat=mx.geom_quat.at[g].set(quat),
                    geom_rbound=mx.geom_rbound.at[g].set(jnp.linalg.norm(half)),
                    geom_aabb=mx.geom_aabb.at[g].set(jnp.concatenate([jnp.zeros(3), half])),
                )
                d = mjx.kinematics(m, data.replace(qpos=qpos))
                # pairs whose bounding spheres meet: more than `max_pairs` of them and the cull may drop one
                near = (
                    jnp.linalg.norm(d.geom_xpos[pairs[:, 0]] - d.geom_xpos[pairs[:, 1]], axis=-1)
                    - m.geom_rbound[pairs[:, 0]]
                    - m.geom_rbound[pairs[:, 1]]
                    < 0
                )
                d = mjx.collision(m, d)
                c = d._impl.contact
                # each contact's (robot geom, obstacle) cell; contacts of other pairs cannot exist by the filter
                is_robot = jnp.any(c.geom[:, :, None] == robot[None, None], axis=-1)
                side = jnp.where(is_robot[:, 0], 0, 1)
                mine = jnp.take_along_axis(c.geom, side[:, None], 1)[:, 0]
                other = jnp.take_along_axis(c.geom, (1 - side)[:, None], 1)[:, 0]
                ri = jnp.argmax(mine[:, None] == robot[None], axis=-1)
                oi = jnp.argmax(other[:, None] == obstacles[None], axis=-1)
                cell = jnp.full((3, len(obstacles)), 0.01).at[ri, oi].min(jnp.minimum(c.dist, 0.01))
                return cell, jnp.sum(near) > max_pairs if max_pairs else False

            return jax.jit(jax.vmap(one))

        self._fn = compiled(self.broadphase)
        self._full = compiled(0) if self.broadphase else self._fn
        self.num_fallbacks = 0
        physics = mjx.put_model(physics_model(scene))
        rest = mjx.make_data(physics)

        def settle(qpos, steps):
            def step(d, _):
                return (mjx.step(physics, d), None)

            return jax.lax.scan(step, rest.replace(qpos=qpos), None, length=steps)[0].qpos

        self._settle = jax.jit(jax.vmap(settle, in_axes=(0, None)), static_argnums=1)
        self.compile_s = 0.0
        self._sizes: set = set()

    def distances(self, c: Configs) -> np.ndarray:
        """As `NativeChecker.distances`. With `broadphase` k, MJX's own bounding-sphere cull keeps the k
        nearest robot–obstacle pairs; configurations where more than k pairs are that near are checked
        again without the cull, so the answer is always the full collision's."""
        b = c.robot.shape[0]
        half, pos, quat = self.layout.carry(c)
        rows = [a.astype(np.float32) for a in (self.layout.qpos(c), half, pos, quat)]
        out, crowded = self._call(self._fn, rows, "culled")
        again = np.flatnonzero(crowded)
        if self.broadphase and len(again):
            self.num_fallbacks += len(again)
            out[again] = self._call(self._full, [a[again] for a in rows], "full")[0]
        return out[:b]

    def _call(self, fn, rows: list[np.ndarray], name: str) -> tuple[np.ndarray, np.ndarray]:
        b = len(rows[0])
        size = bucket(b, self.min_batch)
        t0 = time.perf_counter()
        cell, crowded = fn(*(pad(a, size) for a in rows))
        out = np.array(cell)[:b], np.asarray(crowded)[:b]
        self._count((name, size), t0)
        return out

    def _count(self, key, t0: float) -> None:
        """Charge a call's seconds to compilation the first time a shape is seen."""
        if key not in self._sizes:
            self._sizes.add(key)
            self.compile_s += time.perf_counter() - t0

    def __call__(self, c: Configs) -> np.ndarray:
        return _verdict(self.scene, self.distances(c), c.touch, self.tol)

    def settle(self, c: Configs, obj: np.ndarray, steps: int) -> np.ndarray:
        """How far (m) object `obj[b]` moves in `steps` physics steps from configuration `c[b]`."""
        b = c.robot.shape[0]
        size = bucket(b, self.min_batch)
        start = self.layout.qpos(c)
        t0 = time.perf_counter()
        after = np.asarray(self._settle(pad(start.astype(np.float32), size), steps))[:b]
        self._count(("settle", size, steps), t0)
        return _moved(start, after.astype(np.float64), self.scene, obj)


def checker(scene: Scene, engine: str = "mujoco", **kwargs) -> NativeChecker | MJXChecker:
    """The checker of `engine` ("mujoco" or "mjx") for `scene`."""
    if engine == "mujoco":
        return NativeChecker(scene, **kwargs)
    if engine == "mjx":
        return MJXChecker(scene, **kwargs)
    raise ValueError(f"engine must be 'mujoco' or 'mjx', got {engine!r}")
