"""The G-TAMP world: scene, collision verdicts on both engines, motion and the pick/place operators."""

import copy
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from envs import checks, gtamp, motion, operators, scene, spec
from gtamp_jax import voot
from gtamp_jax.problem import Problem, check

ROOT = Path(__file__).resolve().parents[2]
TWO_ROOMS = ROOT / "configs" / "problems" / "two_rooms.toml"
PICK_B1 = [0.0, 0.5, 0.5, 0.3, np.pi, 0.0]  # from the west of b1, facing it
PLACE_B1 = [5.0, 1.0, 0.0]  # inside the shelf


@pytest.fixture(scope="module")
def rooms():
    return spec.load(TWO_ROOMS)


@pytest.fixture(scope="module")
def native(rooms):
    return gtamp.GTAMP(rooms, engine="mujoco")


def door_spec(door: float = 0.8) -> spec.Spec:
    """A 4 x 2 room split at x = 2 by a wall with a door `door` wide around y = 1; a big box waits east."""
    half = (2.0 - door) / 2
    return spec.parse(
        {
            "workspace": {"lo": [0, 0], "hi": [4, 2]},
            "regions": {"east": {"lo": [2.2, 0], "hi": [4, 2]}},
            "robot": {"start": [0.6, 1.0, 0.0]},
            "walls": [
                {"center": [2.0, half / 2], "size": [0.1, half, 0.5]},
                {"center": [2.0, 2 - half / 2], "size": [0.1, half, 0.5]},
            ],
            "objects": [{"name": "big", "size": [0.85, 0.85, 0.3], "pose": [3.4, 1.0, 0.0]}],
            "task": [{"region": "east", "objects": ["big"]}],
        }
    )


def test_the_scene_compiles_with_one_body_per_object_and_only_robot_pairs(rooms):
    sc = scene.build(rooms)
    m = sc.model
    assert sc.num_objects == 3 and len(sc.wall_geoms) == 4 + 2
    assert [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) for g in sc.object_geoms] == [
        "object:b1",
        "object:b2",
        "object:crate",
    ]

    def can(a, b):
        return bool(m.geom_contype[a] & m.geom_conaffinity[b]) or bool(m.geom_contype[b] & m.geom_conaffinity[a])

    for a in range(m.ngeom):
        for b in range(a + 1, m.ngeom):
            robot = a in sc.robot_geoms or b in sc.robot_geoms
            assert can(a, b) == (robot and (a in sc.obstacle_geoms or b in sc.obstacle_geoms)), (
                m.geom(a).name,
                m.geom(b).name,
            )
    assert mujoco.MjModel.from_xml_string(sc.xml).ngeom == m.ngeom  # the MJCF round-trips


def test_native_verdicts_match_plain_mj_collision(rooms):
    """The sensor-based native path against mj_kinematics + mj_collision on the same configurations."""
    sc = scene.build(rooms)
    rng = np.random.default_rng(0)
    b, n = 300, sc.num_objects
    objects = np.repeat(np.array([o.pose for o in rooms.objects])[None], b, 0)
    robot = np.column_stack(
        [
            rng.uniform(0, 6, b),
            rng.uniform(0, 4, b),
            rng.uniform(-3, 3, b),
            rng.uniform(-0.5, 0.5, b),
            rng.uniform(0, 0.45, b),
            rng.uniform(0, 0.3, b),
        ]
    )
    c = checks.configs(
        robot,
        objects,
        rng.integers(-1, n, b),
        np.column_stack([rng.uniform(0.3, 0.6, b), rng.uniform(-0.1, 0.1, b), rng.uniform(-3, 3, b)]),
        rng.integers(-1, n, b),
    )
    got = checks.checker(sc, "mujoco")(c)
    layout = checks._Layout(sc)
    half, pos, quat = layout.carry(c)
    qpos = layout.qpos(c)
    m = scene.free_carry(mujoco.MjModel.from_xml_string(sc.xml))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)  # the base's bounding volumes predate the carry box
    d = mujoco.MjData(m)
    want = np.empty(b, bool)
    for i in range(b):
        g = sc.carry_geom
        m.geom_size[g], m.geom_pos[g], m.geom_quat[g] = half[i], pos[i], quat[i]
        m.geom_rbound[g], m.geom_aabb[g] = np.linalg.norm(half[i]), np.r_[0, 0, 0, half[i]]
        d.qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        hits = [(d.contact.geom1[k], d.contact.geom2[k]) for k in range(d.ncon) if d.contact.dist[k] < -checks.TOL]
        touch = sc.object_geoms[c.touch[i]] if c.touch[i] >= 0 else -1
        want[i] = not [h for h in hits if set(h) != {sc.gripper_geom, touch}]
    assert 0.2 < want.mean() < 0.9
    np.testing.assert_array_equal(got, want)


def test_a_known_clear_plan_scores_as_computed_and_blocked_ones_fail(rooms, native):
    s0 = native.init_state()
    step = jax.jit(native.step)

    def k(v):
        return jnp.asarray(np.pad(v, (0, native.kappa_dim - len(v))), jnp.float32)

    picked = step(s0, jnp.int32(0), k(PICK_B1))
    assert bool(picked.feasible) and int(picked.state.held) == 0
    # the base stands west of b1, its front edge 0.3 × reach beyond b1's bounding circle; the motion from the start
    base = np.asarray(picked.state.robot)
    radius = 0.5 * np.hypot(0.3, 0.3)
    np.testing.assert_allclose(base, [2.0 - 0.25 - radius - 0.3 * 0.45, 0.8, 0.0], atol=1e-5)
    roadmap_cost = native.roadmap.plan(
        np.array([rooms.robot.start]),
        base[None].astype(np.float64),
        checks.Configs(
            np.zeros((1, 6)),
            np.array([[o.pose for o in rooms.objects]]),
            np.array([-1]),
            np.zeros((1, 3)),
            np.array([-1]),
        ),
    ).length[0]
    assert float(picked.reward) == pytest.approx(-native.rewards.length * roadmap_cost, abs=1e-5)
    placed = step(picked.state, jnp.int32(1), k(PLACE_B1))
    assert bool(placed.feasible) and bool(placed.state.placed[0]) and int(placed.state.held) == -1
    np.testing.assert_allclose(np.asarray(placed.state.objects[0]), PLACE_B1, atol=1e-5)
    assert 0.8 < float(placed.reward) < 1.0  # one object placed, minus the drive through the door
    # blocked: a pick whose base would stand in the south boundary wall; a place outside the shelf;
    # a place onto the crate's spot; a pick with the hand full
    south = step(s0, jnp.int32(0), k([0.0, 0.5, 0.5, 1.0, -np.pi / 2, 0.0]))
    assert not bool(south.feasible) and float(south.reward) == -2.0
    np.testing.assert_array_equal(np.asarray(south.state.objects), np.asarray(s0.objects))
    assert not bool(step(picked.state, jnp.int32(1), k([4.62, 1.0, 0.0])).feasible)  # half outside
    crowded = picked.state._replace(objects=picked.state.objects.at[2].set(jnp.array([5.0, 1.0, 0.0])))
    assert not bool(step(crowded, jnp.int32(1), k(PLACE_B1)).feasible)
    assert not bool(step(picked.state, jnp.int32(0), k(PICK_B1)).feasible)


def test_a_pick_out_of_reach_or_missing_the_object_is_infeasible(rooms):
    s = operators.World(
        np.array([[1.0, 2.0, 0.0]] * 3),
        np.zeros((3, 3)),
        np.array([[o.pose for o in rooms.objects]] * 3),
        np.full(3, -1),
        np.zeros((3, 3)),
        np.zeros((3, 3), bool),
        np.zeros(3, bool),
    )
    far = [0.0, 1.0, 0.5, 1.0, np.pi, 0.0]  # base at the far end, fingers deep: beyond reach
    miss = [np.pi / 6, 0.5, 0.5, 1.0, np.pi, np.pi / 6]  # turned away: the ray passes the box
    ok = operators.pick(rooms, s, np.zeros(3, int), np.array([PICK_B1, far, miss])).ok
    np.testing.assert_array_equal(ok, [True, False, False])


def test_the_motion_goes_around_the_divider_through_the_door(rooms, native):
    start, goal = np.array([[1.0, 1.0, 0.0]]), np.array([[4.0, 1.0, 0.0]])
    tmpl = checks.Configs(
        np.zeros((1, 6)), np.array([[o.pose for o in rooms.objects]]), np.array([-1]), np.zeros((1, 3)), np.array([-1])
    )
    m = native.roadmap.plan(start, goal, tmpl)
    assert m.feasible[0]
    path = m.paths[0]
    assert m.length[0] > 4.4  # the straight line (3 m) crosses the wall; via the door's corner (3, 2.6): 4.45 m
    crossing = path[np.argmin(np.abs(path[:, 0] - 3.0))]
    assert 2.5 < crossing[1] < 3.8
    assert native.check(
        checks.Configs(
            np.concatenate([path, np.zeros((len(path), 3))], -1),
            np.repeat(tmpl.objects, len(path), 0),
            np.full(len(path), -1),
            np.zeros((len(path), 3)),
            np.full(len(path), -1),
        )
    ).all()
    assert motion.estimate(start, goal)[0] == pytest.approx(3.0)


def test_a_held_object_collides_along_the_path():
    s = door_spec()
    problem = gtamp.GTAMP(s, engine="mujoco")
    start, goal = np.array([[0.6, 1.0, 0.0]]), np.array([[3.0, 0.4, 0.0]])
    objects = np.array([[[3.4, 1.6, 0.0]]])
    empty = checks.Configs(np.zeros((1, 6)), objects, np.array([-1]), np.zeros((1, 3)), np.array([-1]))
    carrying = empty._replace(held=np.array([0]), carry=np.array([[0.75, 0.0, 0.0]]))
    assert problem.roadmap.plan(start, goal, empty).feasible[0]
    assert not problem.roadmap.plan(start, goal, carrying).feasible[0]  # 0.85 m of box through a 0.8 m door


def test_k_place_places_k_objects_with_fixed_picks(rooms):
    with open(TWO_ROOMS, "rb") as fh:
        data = copy.deepcopy(tomllib.load(fh))
    p = gtamp.GTAMP(
        spec.parse(data),
        engine="mujoco",
        skeleton=[operators.Operator("kplace", (0, 1), "shelf")],
        pick_kappa=[0.0, 0.5, 0.5, 0.0, -np.pi / 2, 0.0],
    )
    assert p.kappa_dim == 6 and p.space(0).dim == 6
    s0 = p.init_state()
    out = jax.jit(p.step)(s0, jnp.int32(0), jnp.asarray([5.0, 1.0, 0.0, 5.4, 0.5, np.pi], jnp.float32))
    assert bool(out.feasible) and bool(out.goal) and np.asarray(out.state.placed)[:2].all()
    bad = jax.jit(p.step)(s0, jnp.int32(0), jnp.asarray([5.0, 1.0, 0.0, 5.05, 1.05, np.pi], jnp.float32))
    assert not bool(bad.feasible)  # the second box onto the first


@pytest.mark.slow
def test_the_problem_follows_the_protocol_and_voot_solves_it(native):
    assert isinstance(native, Problem)
    check(native)
    assert native.describe() == ["pick(b1)", "place(b1, shelf)", "pick(b2)", "place(b2, shelf)"]
    res = voot.search(native, 300, seed=0, config=voot.VOOTConfig(batch=8))
    assert res.status == "goal" and len(res.best_plan) == 4


def test_bad_skeletons_and_engines_fail(rooms):
    with pytest.raises(ValueError, match=r"skeleton\[0\]\.region: unknown region 'attic'"):
        gtamp.GTAMP(rooms, skeleton=[operators.Operator("place", (0,), "attic")])
    with pytest.raises(ValueError, match=r"skeleton\[0\]\.kind: 'push'"):
        gtamp.GTAMP(rooms, skeleton=[operators.Operator("push", (0,))])
    with pytest.raises(ValueError, match="engine must be 'mujoco' or 'mjx'"):
        gtamp.GTAMP(rooms, engine="bullet")


@pytest.fixture(scope="module")
def mjx(rooms):
    return gtamp.GTAMP(rooms, engine="mjx")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_both_engines_give_identical_verdicts_on_random_kappa(rooms, native, mjx):
    """≥ 1,000 random κ over pick, place and a second pick, with motions, on MJX and native MuJoCo."""
    rng = np.random.default_rng(3)
    s0 = jax.tree.map(np.asarray, native.init_state())
    picked = native.step_batch(
        jax.tree.map(lambda a: a[None], s0), np.array([0]), np.array([PICK_B1], np.float32)
    ).state
    placed = native.step_batch(picked, np.array([1]), np.array([PLACE_B1 + [0, 0, 0]], np.float32)).state
    cases = [(jax.tree.map(lambda a: a[None], s0), 0, 450), (picked, 1, 450), (placed, 2, 300)]
    seen = 0
    for state, depth, count in cases:
        box = native.space(depth)
        kappa = np.zeros((count, native.kappa_dim), np.float32)
        kappa[:, : box.dim] = rng.uniform(box.lo, box.hi, (count, box.dim))
        states = operators.World(*(np.repeat(a, count, 0) for a in state))
        a = native.step_batch(states, np.full(count, depth), kappa)
        b = mjx.step_batch(states, np.full(count, depth), kappa)
        assert 0.05 < a.feasible.mean() < 0.95
        np.testing.assert_array_equal(a.feasible, b.feasible)
        np.testing.assert_allclose(a.reward, b.reward, atol=1e-4)
        seen += count
    assert seen >= 1000


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_settling_flags_a_pushed_object_on_both_engines(rooms, native, mjx):
    objects = np.array([[o.pose for o in rooms.objects]] * 3)
    objects[1, 0], objects[1, 2] = [2.0, 0.8, 0.0], [2.28, 0.8, 0.0]  # b1 and the crate overlap by 4.5 cm
    objects[2, 0] = [2.12, 3.1, 0.0]  # b1 14.5 cm into the crate
    c = checks.configs(np.tile([1.0, 2.0, 0, 0, 0, 0], (3, 1)), objects)
    a = native.check.settle(c, np.zeros(3, int), 100)
    b = mjx.check.settle(c, np.zeros(3, int), 100)
    assert a[0] < 0.002 and a[1] > 0.01 and a[2] > 0.1
    np.testing.assert_allclose(a, b, atol=0.005)
    settled = gtamp.GTAMP(rooms, engine="mujoco", settle=100, scene=native.scene)
    s0 = jax.tree.map(lambda x: np.asarray(x)[None], settled.init_state())
    picked = settled.step_batch(s0, np.array([0]), np.array([PICK_B1], np.float32))
    placed = settled.step_batch(picked.state, np.array([1]), np.array([PLACE_B1 + [0, 0, 0]], np.float32))
    assert placed.feasible[0]
    with pytest.raises(ValueError, match="settle must be >= 0"):
        gtamp.GTAMP(rooms, settle=-1)


def test_clearing_objects_from_a_volume_is_rewarded(rooms, native):
    """The crate stands in a corridor rectangle; picking it and setting it down elsewhere clears it."""
    corridor = spec.corners(np.array([2.3, 3.1]), np.array(0.0), np.array([0.4, 0.4]))[None]
    p = gtamp.GTAMP(
        rooms,
        skeleton=[operators.Operator("pick", (2,)), operators.Operator("place", (2,), "west")],
        rewards=gtamp.Rewards(cleared=1.0, length=0.0),
        volume=corridor,
        scene=native.scene,
    )
    s0 = jax.tree.map(lambda a: np.asarray(a)[None], p.init_state())
    np.testing.assert_array_equal(p.clear_of_volume(s0.objects, s0.held), [[True, True, False]])
    picked = p.step_batch(s0, np.array([0]), np.array([[0.0, 0.5, 0.5, 0.3, -np.pi / 2, 0.0]], np.float32))
    assert picked.feasible[0] and picked.reward[0] == 0.0  # held: not yet clear
    away = p.step_batch(picked.state, np.array([1]), np.array([[1.0, 1.0, 0.0, 0, 0, 0]], np.float32))
    back = p.step_batch(picked.state, np.array([1]), np.array([[2.3, 3.0, 0.0, 0, 0, 0]], np.float32))
    assert away.feasible[0] and away.reward[0] == 1.0
    assert back.feasible[0] and back.reward[0] == 0.0


def test_a_motion_between_connected_regions_passes_through_their_connecting_region():
    s = spec.parse(
        {
            "workspace": {"lo": [0, 0], "hi": [6, 4]},
            "regions": {"a": {"lo": [0, 0], "hi": [2, 4]}, "b": {"lo": [4, 0], "hi": [6, 4]}},
            "connecting": [{"between": ["a", "b"], "lo": [2.6, 3.0], "hi": [3.4, 3.8]}],
            "robot": {"start": [1.0, 1.0, 0.0]},
            "objects": [{"name": "box", "size": [0.3, 0.3, 0.3], "pose": [5.0, 3.0, 0.0]}],
            "task": [{"region": "b", "objects": ["box"]}],
        }
    )
    p = gtamp.GTAMP(s)
    tmpl = checks.Configs(
        np.zeros((2, 6)), np.array([[[5.0, 3.0, 0.0]]] * 2), np.full(2, -1), np.zeros((2, 3)), np.full(2, -1)
    )
    m = p.roadmap.plan(np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]]), np.array([[5.0, 1.0, 0.0], [1.5, 3.0, 0.0]]), tmpl)
    assert m.feasible.all()
    inside = s.connecting[0].region.contains(m.paths[0][:, None, :2])
    assert inside.any() and m.length[0] > 5.6  # up to y >= 3 and back down: at least 2 · √8 m, not 4 m
    assert m.length[1] == pytest.approx(motion.estimate(np.array([[1.0, 1.0, 0.0]]), np.array([[1.5, 3.0, 0.0]]))[0])


def test_with_two_connecting_regions_a_motion_takes_the_one_left_open():
    north = {"between": ["a", "b"], "lo": [2.6, 3.0], "hi": [3.4, 3.8]}
    south = {"between": ["a", "b"], "lo": [2.6, 0.2], "hi": [3.4, 1.0]}

    def rooms(connecting):
        return spec.parse(
            {
                "workspace": {"lo": [0, 0], "hi": [6, 4]},
                "regions": {"a": {"lo": [0, 0], "hi": [2, 4]}, "b": {"lo": [4, 0], "hi": [6, 4]}},
                "connecting": connecting,
                "robot": {"start": [1.0, 2.0, 0.0]},
                "objects": [
                    {"name": "plug", "size": [0.8, 0.8, 0.3], "pose": [3.0, 3.4, 0.0]},  # fills the north one
                    {"name": "box", "size": [0.3, 0.3, 0.3], "pose": [5.0, 3.0, 0.0]},
                ],
                "task": [{"region": "b", "objects": ["box"]}],
            }
        )

    start, goal = np.array([[1.0, 2.0, 0.0]]), np.array([[5.0, 2.0, 0.0]])
    objects = np.array([[[3.0, 3.4, 0.0], [5.0, 3.0, 0.0]]])
    both = rooms([north, south])
    m = gtamp.GTAMP(both).roadmap.plan(start, goal, checks.configs(np.zeros((1, 6)), objects))
    assert m.feasible[0]
    assert both.connecting[1].region.contains(m.paths[0][:, None, :2]).any()
    blocked = gtamp.GTAMP(rooms([north])).roadmap.plan(start, goal, checks.configs(np.zeros((1, 6)), objects))
    assert not blocked.feasible[0]


def carrying_queries(seed: int, n: int, remember: int = 0):
    """The corridor scene and `n` motions from its start to random goals, carrying the target (edge
    verdicts not remembered between queries unless `remember`, so that each query searches afresh)."""
    problem = gtamp.GTAMP(
        spec.load("configs/problems/fetch_corridor.toml"), engine="mujoco", roadmap={"remember": remember}
    )
    rng = np.random.default_rng(seed)
    goals = np.stack([rng.uniform(2.0, 7.6, n), rng.uniform(1.4, 2.6, n), rng.uniform(-np.pi, np.pi, n)], -1)
    start = np.repeat(np.array([[0.8, 2.0, 0.0]]), n, 0)
    objects = np.array([[o.pose for o in problem.spec.objects]])
    tmpl = checks.Configs(
        np.zeros((n, 6)), np.repeat(objects, n, 0), np.full(n, 0), np.repeat([[0.55, 0.0, 0.0]], n, 0), np.full(n, -1)
    )
    return problem, start, goals, tmpl


def test_a_motions_verdict_is_the_same_alone_and_in_a_batch():
    """The search's answer is the shortest valid path's (lazy rounds, then one exact sweep), so it cannot
    depend on the edges that other queries of its batch happened to check."""
    problem, start, goals, tmpl = carrying_queries(seed=0, n=12)
    together = problem.roadmap.plan(start, goals, tmpl)
    for i in range(len(goals)):
        alone = problem.roadmap.plan(start[i : i + 1], goals[i : i + 1], checks.Configs(*(a[i : i + 1] for a in tmpl)))
        assert alone.feasible[0] == together.feasible[i]
        if alone.feasible[0]:
            assert alone.length[0] == pytest.approx(together.length[i], rel=1e-6)


def test_a_segments_poses_do_not_depend_on_the_other_segments_of_its_batch():
    """A short segment checked beside a long one is checked at the same poses as alone, so a query's
    direct path and its connections to the roadmap get one verdict whatever else is planned with it."""
    a = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    b = np.array([[1.3, 1.1, 0.5], [5.0, 3.0, -2.0]])
    alone, both = motion._segments(a[:1], b[:1], 0.05), motion._segments(a, b, 0.05)
    m = alone.shape[1]
    assert both.shape[1] > m
    np.testing.assert_allclose(both[0, :m], alone[0])
    np.testing.assert_allclose(both[0, m:], np.broadcast_to(b[0], both[0, m:].shape))
    for poses in both:
        step = np.diff(poses, axis=0)
        assert (np.linalg.norm(step[:, :2], axis=-1) + np.abs(step[:, 2]) <= 0.05 + 1e-12).all()


def test_the_sweep_after_the_lazy_rounds_gives_the_lazy_searchs_answers(monkeypatch):
    """Checking every remaining edge at once (from the first round here) and lazy rounds alone agree on
    every verdict and cost, blocked goals included."""
    problem, start, goals, tmpl = carrying_queries(seed=1, n=16)
    answers = {}
    for rounds in (0, 10**6):
        monkeypatch.setattr(motion, "LAZY_ROUNDS", rounds)
        answers[rounds] = problem.roadmap.plan(start, goals, tmpl)
    swept, lazy = answers[0], answers[10**6]
    np.testing.assert_array_equal(swept.feasible, lazy.feasible)
    assert 0 < lazy.feasible.sum() < len(goals)  # both kinds of answer are tested
    np.testing.assert_allclose(swept.length[swept.feasible], lazy.length[lazy.feasible], rtol=1e-6)
    assert swept.checks > lazy.checks  # the sweep checked edges no lazy round needed


@pytest.mark.slow
def test_goals_in_a_pocket_and_a_boxed_in_start_are_settled_by_their_components():
    """A row of boxes across the loading room's open side walls its inside off: goals in there, and
    every goal of a start in there, are infeasible once the smaller component closes — the verdicts
    and costs of checking every edge, at a fraction of the checks."""
    from envs.packing import Packing

    problem = Packing("tight")
    n = len(problem.spec.objects)
    row = np.array([[4.35, 0.6 + 0.15 + 0.3 * i, 0.0] for i in range(10)])
    objects = np.concatenate([row, [[100.0 + 2.0 * i, 0.0, 0.0] for i in range(10, n)]])[None]
    starts = np.array([[1.6, 2.0, np.pi]] * 4 + [[5.5, 2.0, 0.0]] * 2)
    goals = np.array(
        [[5.5, 1.5, 0.0], [6.0, 2.8, 1.0], [2.0, 1.0, 0.0], [3.0, 3.0, -2.0], [1.6, 2.0, np.pi], [2.5, 1.0, 0.0]]
    )
    tmpl = checks.Configs(np.zeros((6, 6)), np.repeat(objects, 6, 0), np.full(6, -1), np.zeros((6, 3)), np.full(6, -1))
    answers = {}
    for flood in (True, False):
        roadmap = motion.Roadmap(problem.scene, problem.check, remember=0, pockets=flood)
        answers[flood] = roadmap.plan(starts, goals, tmpl)
    np.testing.assert_array_equal(answers[True].feasible, [False, False, True, True, False, False])
    np.testing.assert_array_equal(answers[True].feasible, answers[False].feasible)
    np.testing.assert_allclose(answers[True].length, answers[False].length, rtol=1e-6)
    assert answers[True].checks < answers[False].checks / 2


@pytest.mark.slow
def test_remembered_edge_verdicts_give_the_same_answers_with_fewer_checks():
    """Queries among one obstacle layout share its edges' verdicts: a second batch to other goals gets
    the answers a fresh roadmap gives, checking fewer configurations; another layout starts afresh."""
    fresh, start, goals, tmpl = carrying_queries(seed=1, n=16)
    kept = gtamp.GTAMP(fresh.spec, engine="mujoco", roadmap={"remember": 4})
    feasible = []
    for rows in (slice(0, 8), slice(8, 16)):
        part = checks.Configs(*(a[rows] for a in tmpl))
        a, b = fresh.roadmap.plan(start[rows], goals[rows], part), kept.roadmap.plan(start[rows], goals[rows], part)
        np.testing.assert_array_equal(a.feasible, b.feasible)
        np.testing.assert_allclose(a.length[a.feasible], b.length[b.feasible], rtol=1e-9)
        feasible += list(b.feasible)
        fresh_checks, kept_checks = a.checks, b.checks
    assert 0 < sum(feasible) < 16 and kept_checks < fresh_checks  # both kinds of answer; the second batch reuses
    assert len(kept.roadmap.verdicts) == 1
    moved = tmpl._replace(objects=tmpl.objects + np.array([0.0, 0.05, 0.0]))
    kept.roadmap.plan(start[:2], goals[:2], checks.Configs(*(a[:2] for a in moved)))
    assert len(kept.roadmap.verdicts) == 2


def test_per_object_verdicts_and_the_halo_give_the_same_answers_with_fewer_checks():
    """Edge verdicts kept per (carried configuration, object, pose) and the halo around blocked paths give
    every query the answers of a fresh roadmap; a second layout that moves one object re-uses the others'
    verdicts and checks less than the first."""
    fresh, start, goals, tmpl = carrying_queries(seed=2, n=12)
    kept = gtamp.GTAMP(fresh.spec, engine="mujoco", roadmap={"remember": 0, "per_object": 256, "halo": 2})
    moved = tmpl._replace(objects=tmpl.objects.copy())
    moved.objects[:, 3, 1] += 0.1
    for layout in (tmpl, moved):
        a, b = fresh.roadmap.plan(start, goals, layout), kept.roadmap.plan(start, goals, layout)
        np.testing.assert_array_equal(a.feasible, b.feasible)
        np.testing.assert_allclose(a.length[a.feasible], b.length[b.feasible], rtol=1e-9)
        assert 0 < a.feasible.sum() < len(goals)
    first = kept.roadmap.num_checks
    again = gtamp.GTAMP(fresh.spec, engine="mujoco", roadmap={"remember": 0, "per_object": 256, "halo": 2})
    again.roadmap.plan(start, goals, tmpl)
    alone = again.roadmap.num_checks
    assert first - alone < alone  # the moved layout cost less than the first one
