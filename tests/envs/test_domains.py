"""Packing (the tight layout) and fetching (the corridor): hand-made plans score as computed by hand;
tiny instances are solved."""

from pathlib import Path

import jax
import numpy as np
import pytest

from envs import operators, spec
from envs.fetching import FETCH_PICK, Fetching
from envs.packing import ARRIVAL, PICK, Packing
from experiments.planning import _domain_counts, count_curve, curve
from gtamp_jax import voot

ROOT = Path(__file__).resolve().parents[2]
PI = np.pi


def batch(state):
    return jax.tree.map(lambda a: np.asarray(a)[None], state)


def motion_cost(problem, start, goal, template):
    m = problem.roadmap.plan(start, goal, template)
    assert m.feasible[0]
    return m.length[0]


@pytest.fixture(scope="module")
def two_boxes():
    return Packing("tight", num_big=0, num_small=2, per_node=2)


def test_a_hand_made_two_box_packing_scores_as_computed(two_boxes):
    p = two_boxes
    s0 = batch(p.init_state())
    kappa = np.array([[6.3, 3.0, PI, 6.3, 2.4, PI]], np.float32)
    out = p.step_batch(s0, np.array([0]), kappa)
    assert out.feasible[0] and out.goal[0] and p.num_placed(out.state)[0] == 2
    # by hand: arrive, pick with the fixed grasp, carry, place; twice
    s = operators.World(*(np.asarray(a, np.float64) if np.asarray(a).dtype.kind == "f" else np.asarray(a) for a in s0))
    expected = 0.0
    for j, target in enumerate(kappa[0].reshape(2, 3).astype(np.float64)):
        s = p.arrive(s, np.array([j]))
        assert np.allclose(s.objects[0, j], ARRIVAL)
        picked = operators.pick(p.spec, s, np.array([j]), np.array([PICK]))
        lp = motion_cost(p, s.robot, picked.goal_base, picked.motion)
        placed = operators.place(p.spec, picked.after, np.array([j]), "room", np.array([True]), target[None])
        lq = motion_cost(p, picked.after.robot, placed.goal_base, placed.motion)
        expected += np.exp(-0.1 * (lp + lq))
        s = placed.after
    assert out.reward[0] == pytest.approx(expected, rel=1e-5)
    np.testing.assert_allclose(out.state.objects[0], [[6.3, 3.0, -PI], [6.3, 2.4, -PI]], atol=1e-5)


def test_the_estimated_twin_scores_straight_line_motions_and_plans_none(two_boxes):
    p = two_boxes
    twin = p.estimated()
    assert twin is p.estimated() and twin.estimated() is twin and not p.estimate_motion
    assert twin.scene is p.scene and twin.check is p.check and twin.roadmap is p.roadmap
    kappa = np.array([[6.3, 3.0, PI, 6.3, 2.4, PI]], np.float32)
    before = p.num_motion_checks
    checked = p.step_batch(batch(p.init_state()), np.array([0]), kappa)
    estimated = twin.step_batch(batch(p.init_state()), np.array([0]), kappa)
    assert p.num_motion_checks > before and twin.num_motion_checks == 0
    assert estimated.feasible[0] and estimated.goal[0]
    np.testing.assert_allclose(estimated.state.objects, checked.state.objects)
    assert estimated.reward[0] == pytest.approx(checked.reward[0])  # the empty room's paths are straight lines


def test_voot_rolls_out_on_estimated_motions_without_planning_any():
    p = Packing("tight", num_big=0, num_small=4, per_node=2)
    res = voot.search(p, 16, seed=0, attempts=20, rollout=5, rollout_motion="estimated")
    assert res.num_rollout_steps > 0 and p.num_motion_checks > 0 and p.estimated().num_motion_checks == 0


@pytest.mark.parametrize(
    "second, why",
    [
        ([6.35, 3.05, PI], "onto the first box"),
        ([6.5, 3.3, PI], "half outside the room"),
        ([6.3, 1.5, 0.0], "turned the other way, the base would stand in the room's east wall"),
    ],
)
def test_a_bad_second_placement_is_infeasible(two_boxes, second, why):
    out = two_boxes.step_batch(
        batch(two_boxes.init_state()), np.array([0]), np.array([[6.3, 3.0, PI, *second]], np.float32)
    )
    assert not out.feasible[0] and out.reward[0] == -2.0, why


def three_box_kappas(seed: int) -> tuple[Packing, np.ndarray]:
    """A 3-box k-place and 300 random κ for it, the first three hand-made: three boxes along the east
    wall, the same with the last box half outside the room, and with the second box onto the first."""
    three = Packing("tight", num_big=0, num_small=3, per_node=3)
    rng = np.random.default_rng(seed)
    lo, hi = (np.asarray(a) for a in (three.space(0).lo, three.space(0).hi))
    kappa = rng.uniform(lo, hi, (300, 9)).astype(np.float32)
    kappa[:3] = [[6.3, 3.0, PI, 6.3, 2.4, PI, 6.3, 1.8, PI]] * 3
    kappa[1, 6:] = [6.5, 3.3, PI]
    kappa[2, 3:6] = [6.35, 3.05, PI]
    return three, kappa


@pytest.mark.slow
def test_a_k_place_decides_as_its_boxes_one_at_a_time_and_plans_only_what_geometry_leaves():
    three, kappa = three_box_kappas(seed=0)
    ones = Packing("tight", num_big=0, num_small=3, per_node=1)
    out = three.step_batch(
        jax.tree.map(lambda a: np.repeat(a, len(kappa), 0), batch(three.init_state())),
        np.zeros(len(kappa), np.int64),
        kappa,
    )
    s, feasible, total = (
        jax.tree.map(lambda a: np.repeat(a, len(kappa), 0), batch(ones.init_state())),
        np.ones(len(kappa), bool),
        0.0,
    )
    for j in range(3):
        step = ones.step_batch(s, np.full(len(kappa), j), kappa[:, 3 * j : 3 * j + 3])
        feasible &= step.feasible
        total = total + np.where(step.feasible, step.reward, 0.0)
        s = step.state
    np.testing.assert_array_equal(out.feasible, feasible)
    assert feasible[0] and not feasible[1:3].any() and 0 < feasible.sum() < len(kappa) - 10
    np.testing.assert_allclose(out.reward[feasible], total[feasible], rtol=1e-5)
    assert (out.reward[~feasible] == -2.0).all()

    planned = []
    plan = three.roadmap.plan
    three.roadmap.plan = lambda start, goal, template: planned.append(len(start)) or plan(start, goal, template)
    three.step_batch(batch(three.init_state()), np.array([0]), kappa[1:2])
    three.step_batch(batch(three.init_state()), np.array([0]), kappa[:1])
    assert planned == [6]  # none for the κ whose last box is out, its six motions in one batch for the good one


@pytest.mark.slow
def test_screen_counts_the_boxes_that_pass_in_order_and_never_passes_an_infeasible_kappa():
    three, kappa = three_box_kappas(seed=1)
    states = jax.tree.map(lambda a: np.repeat(a, len(kappa), 0), batch(three.init_state()))
    depth = np.zeros(len(kappa), np.int64)
    passed = three.screen_batch(states, depth, kappa)
    out = three.step_batch(states, depth, kappa)
    assert three.parts(0) == 3 and list(passed[:3]) == [3, 2, 1]
    np.testing.assert_array_equal(passed == 3, out.feasible)  # three boxes in an empty room: no motion fails
    assert 0 < out.feasible.sum() < len(kappa) - 10
    jitted = np.asarray(jax.jit(jax.vmap(three.screen))(states, depth.astype(np.int32), kappa))
    np.testing.assert_array_equal(jitted, passed)


@pytest.mark.slow
def test_screened_voot_places_more_boxes_than_unscreened_at_the_same_simulations():
    p = Packing("tight", num_big=1, num_small=5, per_node=3)
    plain = voot.search(p, 24, seed=0, batch=8)
    screened = voot.search(p, 24, seed=0, batch=8, attempts=50)

    def count(res):
        return int(p.num_placed(p.replay(res.best_plan)[-1].state)[0]) if res.best_plan else 0

    assert screened.num_infeasible < plain.num_infeasible and count(screened) > count(plain)


def test_a_hand_made_plan_packs_all_twenty_boxes_of_the_tight_instance():
    """The full instance is solvable: east side first, a row at a time, the base always west of its box."""
    p = Packing("tight")
    poses = [(6.4, 0.95, PI / 2), (6.4, 3.05, -PI / 2)]  # the two big boxes, in the corners
    poses += [(x, y, PI) for x in (6.4, 6.1) for y in (1.45, 2.55, 1.75, 2.25)]
    poses += [(6.0, 3.15, PI), (6.0, 0.85, PI), (5.8, 1.15, PI), (5.8, 2.85, PI)]
    poses += [(5.8, y, PI) for y in (1.45, 2.55, 1.75, 2.25)] + [(5.5, 3.15, PI), (5.5, 0.85, PI)]
    flat = np.asarray(poses, np.float32).ravel()
    steps = p.replay([flat[i : i + 9] for i in range(0, flat.size, 9)])
    assert len(steps) == 7 and all(s.feasible[0] for s in steps) and steps[-1].goal[0]
    assert p.num_placed(steps[-1].state)[0] == 20
    rewards = np.array([s.reward[0] for s in steps])
    assert np.all((rewards > 0) & (rewards <= [3] * 6 + [2]))


def test_a_sliding_placement_stops_short_of_the_wall_and_the_box_ahead():
    """Set down square to the walls and pushed away from the base: east to the wall, east to the box
    in the same lane, and (a quarter turn, the base north of the box) south to the wall."""
    kappa = np.array([[5.0, 1.0, 3.1, 5.0, 1.1, 3.0, 5.0, 2.5, 1.4]], np.float32)
    slid = Packing("tight", num_big=0, num_small=3, per_node=3, slide=True).replay([kappa[0]])
    assert slid[-1].feasible[0] and slid[-1].goal[0]
    wall = 6.6 - 0.15 - 0.01  # the room's east edge, half a box, the clearance
    np.testing.assert_allclose(
        slid[-1].state.objects[0],
        [[wall, 1.0, -PI], [wall - 0.3 - 0.01, 1.1, -PI], [5.0, 0.6 + 0.15 + 0.01, PI / 2]],
        atol=1e-5,
    )
    kept = Packing("tight", num_big=0, num_small=3, per_node=3).replay([kappa[0]])
    assert not kept[-1].feasible[0]  # set down where κ says, the first two boxes overlap


def test_a_box_set_down_on_another_is_not_slid_and_is_infeasible():
    p = Packing("tight", num_big=0, num_small=2, per_node=2, slide=True)
    out = p.step_batch(batch(p.init_state()), np.array([0]), np.array([[5.0, 1.0, PI, 6.4, 1.1, PI]], np.float32))
    assert not out.feasible[0] and out.reward[0] == -2.0


@pytest.mark.slow
def test_a_hand_made_plan_of_pushes_from_the_doorway_packs_all_twenty_boxes():
    """With `slide` a plan needs only lanes and orientations: every small box is set down near the open
    side and pushed east; the same κ without sliding stack boxes onto each other."""
    lanes = (1.42, 2.58, 1.78, 2.22)  # outer lanes first, 6 cm apart, so that the base fits past them
    poses = [(6.4, 0.95, PI / 2), (6.4, 3.05, -PI / 2)] + [(5.0, y, PI) for y in lanes] * 2
    poses += [(5.0, y, PI) for y in (3.15, 0.85, 1.15, 2.85, *lanes)] + [(4.6, y, PI) for y in lanes[:2]]
    flat = np.asarray(poses, np.float32).ravel()
    plan = [flat[i : i + 9] for i in range(0, flat.size, 9)]
    p = Packing("tight", slide=True)
    steps = p.replay(plan)
    assert len(steps) == 7 and all(s.feasible[0] for s in steps) and steps[-1].goal[0]
    assert p.num_placed(steps[-1].state)[0] == 20
    placed = np.asarray(steps[-1].state.objects[0])
    assert placed[2:, 0].min() > 5.0  # every small box moved east of where it was set down
    assert not Packing("tight").replay(plan)[-1].feasible[0]


@pytest.mark.slow
def test_a_tiny_packing_is_solved_by_voot():
    p = Packing("tight", num_big=1, num_small=2, per_node=3)
    res = voot.search(p, 150, seed=0, batch=8)
    assert res.status == "goal" and len(res.best_plan) == 1


@pytest.mark.slow
def test_the_objects_placed_curve_follows_the_best_plan_and_ends_at_its_count():
    p = Packing("tight", num_big=1, num_small=5, per_node=3)
    res = voot.search(p, 60, seed=0, batch=8)
    at, _ = curve(res.history)
    placed = count_curve(p, res, at)["objects_placed_curve"]
    assert len(placed) == len(at) and placed[-1] == _domain_counts(p, res.best_plan)["objects_placed"] > 0
    # each point is the replayed best plan's count at that simulation
    for i in (0, len(at) // 2):
        edge = int(res.best_ends[at[i] - 1])
        path = res.tree.path_to(int(res.tree.edge_node[edge])) + [edge] if edge >= 0 else []
        plan = [res.tree.edge_kappa[e] for e in path if res.tree.edge_feasible[e]]
        assert placed[i] == _domain_counts(p, plan)["objects_placed"]


@pytest.fixture(scope="module")
def corridor():
    return Fetching(str(ROOT / "configs" / "problems" / "fetch_corridor.toml"))


def test_fetching_reward_terms_on_a_hand_made_sequence(corridor):
    p = corridor
    s = batch(p.init_state())
    assert p.obstacles_remaining(jax.tree.map(np.asarray, s))[0] == 7
    assert p.describe()[:2] == ["pick(next)", "place(next, floor)"] and p.describe()[-1] == "pick(target)"
    np.testing.assert_array_equal(p.resolve(p.skeleton[0], s), [1])  # o1 is first along the path
    pick = np.array([list(FETCH_PICK)], np.float32)
    a = p.step_batch(s, np.array([0]), pick)
    assert a.feasible[0] and a.reward[0] == 0.0 and int(a.state.held[0]) == 1
    away = np.array([[1.0, 0.6, 0.0, 0, 0, 0]], np.float32)  # in the dock, clear of the volume
    b = p.step_batch(a.state, np.array([1]), away)
    held = operators.World(
        *(np.asarray(x, np.float64) if np.asarray(x).dtype.kind == "f" else np.asarray(x) for x in a.state)
    )
    placed = operators.place(p.spec, held, np.array([1]), "floor", np.array([False]), away[:, :3].astype(np.float64))
    length = motion_cost(p, held.robot, placed.goal_base, placed.motion)
    assert b.feasible[0] and bool(b.state.cleared[0])
    assert b.reward[0] == pytest.approx(min(1.0 / length, 2.0), rel=1e-5)
    assert p.obstacles_remaining(b.state)[0] == 6
    c = p.step_batch(b.state, np.array([2]), pick)  # a pick after a clearing place
    assert c.feasible[0] and c.reward[0] == 1.0 and int(c.state.held[0]) == 2
    back = np.array([[1.2, 2.0, 0.0, 0, 0, 0]], np.float32)  # o2 set down on the path again
    d = p.step_batch(c.state, np.array([3]), back)
    assert d.feasible[0] and not bool(d.state.cleared[0]) and -2.0 <= d.reward[0] < 0
    e = p.step_batch(d.state, np.array([4]), pick)
    assert e.reward[0] == 0.0 and not e.goal[0]


@pytest.mark.slow
def test_a_tiny_fetch_is_solved_by_voot():
    raw = {
        "workspace": {"lo": [0, 0], "hi": [5, 3]},
        "regions": {"floor": {"lo": [0, 0], "hi": [5, 3]}, "dock": {"lo": [0, 0], "hi": [1.2, 3]}},
        "robot": {"start": [0.7, 1.5, 0.0]},
        "objects": [
            {"name": "target", "size": [0.3, 0.3, 0.3], "pose": [4.3, 1.5, 0.0]},
            {"name": "o1", "size": [0.3, 0.3, 0.3], "pose": [2.5, 1.5, 0.0]},
        ],
        "task": [{"region": "dock", "objects": ["target"]}],
    }
    p = Fetching(spec.parse(raw))
    assert p.horizon == 3
    res = voot.search(p, 200, seed=0, batch=8)
    assert res.status == "goal"
    with pytest.raises(ValueError, match="target: unknown object 'ghost'"):
        Fetching(spec.parse(raw), target="ghost")
