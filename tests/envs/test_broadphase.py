"""The exact test of the scene's boxes that settles configurations before the engine: footprints where
MuJoCo puts the geoms, the engine's verdict wherever it decides, every pair as if tested alone, one obstacle
at a time as the roadmap keeps its verdicts, and the same motions with it or without."""

import mujoco
import numpy as np
import pytest
from test_world import carrying_queries

from envs import broadphase, checks, gtamp, motion, scene, spec


def crowded_spec() -> spec.Spec:
    """A 4 x 3 floor with a turned wall and five boxes of different sizes, two of them turned."""
    return spec.parse(
        {
            "workspace": {"lo": [0, 0], "hi": [4, 3]},
            "regions": {"east": {"lo": [3, 0], "hi": [4, 3]}},
            "robot": {"start": [0.5, 0.5, 0.0]},
            "walls": [{"center": [2.0, 1.5], "size": [0.1, 1.2, 0.5], "yaw": 0.6}],
            "objects": [
                {"name": f"b{i}", "size": [0.2 + 0.1 * i, 0.3, 0.2 + 0.1 * i], "pose": [0.8 * i + 0.4, 2.4, 0.4 * i]}
                for i in range(5)
            ],
            "task": [{"region": "east", "objects": ["b0"]}],
        }
    )


def random_configs(s: spec.Spec, b: int, seed: int) -> checks.Configs:
    rng = np.random.default_rng(seed)
    n = len(s.objects)
    (x0, y0), (x1, y1) = s.workspace.lo, s.workspace.hi
    robot = np.column_stack(
        [
            rng.uniform(x0, x1, b),
            rng.uniform(y0, y1, b),
            rng.uniform(-np.pi, np.pi, b),
            rng.uniform(-np.pi, np.pi, b),
            rng.uniform(0, 0.5, b),
            rng.uniform(0, 0.4, b),
        ]
    )
    objects = np.stack(
        [rng.uniform(x0, x1, (b, n)), rng.uniform(y0, y1, (b, n)), rng.uniform(-np.pi, np.pi, (b, n))], -1
    )
    carry = np.column_stack([rng.uniform(0.3, 0.7, b), rng.uniform(-0.2, 0.2, b), rng.uniform(-1, 1, b)])
    return checks.configs(robot, objects, rng.integers(-1, n, b), carry, rng.integers(-1, n, b))


def test_the_footprints_are_where_mujoco_puts_the_robot_geoms():
    sc = scene.build(crowded_spec())
    c = random_configs(sc.spec, 50, seed=0)
    centres, yaws, halves, present = broadphase.footprints(sc, c)
    layout = checks._Layout(sc)
    half, pos, quat = layout.carry(c)
    m, qpos = scene.free_carry(mujoco.MjModel.from_xml_string(sc.xml)), layout.qpos(c)
    d = mujoco.MjData(m)
    for i in range(len(c.robot)):
        m.geom_pos[sc.carry_geom], m.geom_quat[sc.carry_geom] = pos[i], quat[i]
        d.qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, d)
        for k, g in enumerate(sc.robot_geoms):
            if not present[i, k]:
                continue
            np.testing.assert_allclose(centres[i, k], d.geom_xpos[g][:2], atol=1e-9)
            x_axis = d.geom_xmat[g].reshape(3, 3)[:2, 0]
            np.testing.assert_allclose(x_axis, [np.cos(yaws[i, k]), np.sin(yaws[i, k])], atol=1e-9)
            np.testing.assert_allclose(halves[i, k], m.geom_size[g][:2] if k < 2 else half[i, :2], atol=1e-12)
    assert present[:, 2].tolist() == (c.held >= 0).tolist()


@pytest.mark.parametrize("make", [crowded_spec, lambda: spec.load("configs/problems/two_rooms.toml")])
def test_what_the_exact_test_decides_is_the_engines_verdict_and_it_leaves_almost_nothing_open(make):
    s = make()
    sc = scene.build(s)
    c = random_configs(s, 20000, seed=1)
    engine = checks.checker(sc, "mujoco")
    code = broadphase.decide(sc, c, checks.TOL)
    clear = engine(c)
    np.testing.assert_array_equal(clear[code != broadphase.ASK], code[code != broadphase.ASK] == broadphase.CLEAR)
    assert 0.05 < clear.mean() < 0.95 and (code == broadphase.ASK).sum() <= 5  # both verdicts occur
    np.testing.assert_array_equal(broadphase.checked(sc, engine, c, checks.TOL), clear)


def test_the_robot_disk_settles_no_pair_other_than_every_pair_tested_alone():
    s = crowded_spec()
    sc = scene.build(s)
    c = random_configs(s, 3000, seed=4)
    centres, yaws, halves, present = broadphase.footprints(sc, c)
    oc, oy, sizes, on = broadphase._obstacles(sc, c)
    robot_z, obstacle_z = broadphase._heights(sc, c)
    grid = np.meshgrid(np.arange(len(c.robot)), np.arange(3), np.arange(len(sizes)), indexing="ij")
    b, g, o = (a.ravel() for a in grid)
    walls = len(s.walls)
    keep = present[b, g] & on[b, o] & ~((g == 1) & (o >= walls) & (o - walls == c.touch[b]))
    b, g, o = b[keep], g[keep], o[keep]
    planar = broadphase._overlap(centres[b, g], yaws[b, g], halves[b, g], oc[b, o], oy[b, o], sizes[o])
    rise = np.minimum(robot_z[b, g, 1], obstacle_z[o, 1]) - np.maximum(robot_z[b, g, 0], obstacle_z[o, 0])
    every = broadphase._answer(broadphase._past_sides(sc, centres, yaws, halves, present), checks.TOL)
    np.maximum.at(every, b, broadphase._answer(np.minimum(planar, rise), checks.TOL))
    np.testing.assert_array_equal(broadphase.decide(sc, c, checks.TOL), every)
    assert 0.1 < (every == broadphase.CLEAR).mean() < 0.9


@pytest.mark.parametrize("make", [crowded_spec, lambda: spec.load("configs/problems/two_rooms.toml")])
def test_one_obstacle_at_a_time_gives_the_verdicts_of_that_obstacle_alone_in_the_scene(make):
    """`decide_alone` (a compiled float32 kernel) against the float64 test and the engine on layouts that
    hold one object (or only the walls and sides), each row with its own arm and carried box."""
    s = make()
    sc = scene.build(s)
    c = random_configs(s, 20000, seed=7)
    c = c._replace(touch=np.full(len(c.robot), -1))
    rng = np.random.default_rng(0)
    obstacle = rng.integers(-1, len(s.objects), len(c.robot))
    obstacle[obstacle == c.held] = -1
    layout = motion._park_all(c, sc).objects
    rows = np.flatnonzero(obstacle >= 0)
    layout[rows, obstacle[rows]] = c.objects[rows, obstacle[rows]]
    alone = c._replace(objects=layout)
    pose = c.objects[np.arange(len(c.robot)), np.maximum(obstacle, 0)]
    code = broadphase.decide_alone(sc, alone, obstacle, pose, checks.TOL)
    walls = broadphase.decide(sc, c._replace(objects=motion._park_all(c, sc).objects), checks.TOL)
    fair = (obstacle < 0) | (walls == broadphase.CLEAR)  # rows whose walls and sides say nothing either way
    full = broadphase.decide(sc, alone, checks.TOL)
    settled = fair & (code != broadphase.ASK) & (full != broadphase.ASK)
    np.testing.assert_array_equal(code[settled], full[settled])
    clear = checks.checker(sc, "mujoco")(alone)
    np.testing.assert_array_equal(clear[settled], code[settled] == broadphase.CLEAR)
    assert settled.mean() > 0.5 and 0.2 < (code == broadphase.CLEAR).mean() < 0.95 and (obstacle < 0).any()


def test_a_segment_whose_swept_disk_is_apart_is_clear_at_every_pose():
    s = crowded_spec()
    sc = scene.build(s)
    c = random_configs(s, 2000, seed=2)
    rng = np.random.default_rng(3)
    ends = c.robot[:, :3] + np.column_stack(
        [rng.uniform(-0.3, 0.3, (len(c.robot), 2)), rng.uniform(-1, 1, len(c.robot))]
    )
    t = np.linspace(0, 1, 7)[:, None, None]
    poses = c.robot[None, :, :3] + t * (ends - c.robot[:, :3])[None]  # [7, B, 3]
    centre = (poses[0, :, :2] + poses[-1, :, :2]) / 2
    radius = np.linalg.norm(poses[..., :2] - centre, axis=-1).max(0) + broadphase.reach(sc, c)
    apart = broadphase.swept_apart(sc, centre, radius, c)
    check = checks.checker(sc, "mujoco")
    clear = np.stack([check(c._replace(robot=np.concatenate([p, c.robot[:, 3:]], -1))) for p in poses]).all(0)
    assert not (apart & ~clear).any()
    assert apart.sum() >= 30 and (clear & ~apart).any()  # some settled at once, some left to the poses


@pytest.mark.slow
def test_motions_are_the_same_with_the_broad_phase_and_without():
    problem, start, goals, tmpl = carrying_queries(seed=2, n=12)
    bare = gtamp.GTAMP(problem.spec, engine="mujoco", roadmap={"broadphase": False})
    fast, slow = problem.roadmap.plan(start, goals, tmpl), bare.roadmap.plan(start, goals, tmpl)
    np.testing.assert_array_equal(fast.feasible, slow.feasible)
    assert 0 < fast.feasible.sum() < len(goals)
    np.testing.assert_allclose(fast.length[fast.feasible], slow.length[slow.feasible], rtol=1e-9)
    assert fast.checks < slow.checks  # whole segments settled at once
    assert problem.roadmap.num_engine_checks < 0.5 * bare.roadmap.num_engine_checks
