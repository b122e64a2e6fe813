"""A spec solved subproblem by subproblem: the decomposition, look-ahead placement, failures that say why."""

import dataclasses

import numpy as np
import pytest

from envs import bound, chain, fetching, operators
from envs import decompose as decompose_module
from envs import spec as specs
from envs.decompose import (
    APPROACH,
    DETOUR_CANDIDATES,
    PLACE_CANDIDATES,
    Pack,
    Subproblem,
    Unsolvable,
    decompose,
    placing_path,
    subproblem,
)
from envs.fetching import Fetching
from envs.gtamp import GTAMP
from envs.operators import World
from gtamp_jax import sequence_search, voot

pytestmark = pytest.mark.timeout(600)


def _search(problem, budget, seed):
    return voot.search(problem, budget, seed=seed, batch=8, stop_at_goal=True)  # as the shipped spec configs


def test_a_small_spec_decomposes_into_clearing_and_packing_per_object_in_task_order():
    sp = specs.load("configs/problems/two_regions_blocked.toml")
    names = [s.name for s in decompose(sp)]

    def per(b, r):
        return [f"clear-reach({b})", f"clear-place({b}, {r})", f"pack({b}, {r})"]

    # table is ordered (a1, a2); bin is unordered, so its larger object c1 (0.09 m²) goes before c2 (0.06 m²)
    assert names == per("a1", "table") + per("a2", "table") + per("c1", "bin") + per("c2", "bin")
    ahead = {s.name: s.ahead for s in decompose(sp) if s.kind == "pack"}
    assert ahead == {"pack(a1, table)": ("a2",), "pack(a2, table)": (), "pack(c1, bin)": ("c2",), "pack(c2, bin)": ()}


def test_room_says_whether_a_first_placement_leaves_space_for_the_next_object():
    sp = specs.load("configs/problems/lookahead.toml")
    w = GTAMP(sp).init_state()
    s = World(*(np.asarray(a)[None].copy() for a in w))
    objects = s.objects.astype(np.float64)
    middle, end = objects.copy(), objects.copy()
    middle[0, 0] = [3.95, 2.5, 0.0]  # the shelf spans x 3.2..4.7: a 0.4 m box in the middle
    end[0, 0] = [3.45, 2.5, 0.0]  # against the west end: 1.0 m of shelf left for the 0.8 m box
    assert not operators.room(sp, s._replace(objects=middle), (1,), "shelf")[0]
    assert operators.room(sp, s._replace(objects=end), (1,), "shelf")[0]


@pytest.mark.slow
def test_the_lookahead_instance_is_solved_and_its_chained_plan_replays_to_the_goal():
    sp = specs.load("configs/problems/lookahead.toml")
    out = chain.solve(sp, _search, 2000, seed=1)
    assert out.status == "solved", out.failure
    assert out.operations == ["pick(b1)", "place(b1, shelf)", "pick(b2)", "place(b2, shelf)"]
    assert [r["name"] for r in out.subproblems if r["status"] == "goal"] == ["pack(b1, shelf)", "pack(b2, shelf)"]
    whole = GTAMP(sp, skeleton=out.skeleton)
    steps = whole.replay(out.plan)
    assert all(bool(t.feasible[0]) for t in steps) and bool(whole.is_goal(steps[-1].state)[0])
    assert out.best_return == pytest.approx(float(sum(t.reward[0] for t in steps)))
    assert out.assumptions == [{"after": "shelf", "holds": True, "unreachable": []}]


CLOSET = {
    "workspace": {"lo": [0.0, 0.0], "hi": [6.0, 4.0]},
    "robot": {"start": [1.0, 2.0, 0.0]},
    "regions": {"floor": {"lo": [0.0, 0.0], "hi": [3.0, 4.0]}, "closet": {"lo": [3.8, 1.0], "hi": [5.8, 3.0]}},
    "walls": [  # the closet opens west through a 0.8 m gap (y 1.6 .. 2.4)
        {"name": "west_s", "center": [3.5, 1.25], "size": [0.1, 0.7, 0.5]},
        {"name": "west_n", "center": [3.5, 2.75], "size": [0.1, 0.7, 0.5]},
        {"name": "south", "center": [4.7, 0.9], "size": [2.4, 0.1, 0.5]},
        {"name": "north", "center": [4.7, 3.1], "size": [2.4, 0.1, 0.5]},
    ],
    "objects": [
        {"name": "plug", "size": [0.3, 0.8, 0.3], "pose": [1.0, 0.6, 0.0]},
        {"name": "box", "size": [0.3, 0.3, 0.3], "pose": [2.0, 0.6, 0.0]},
    ],
    "task": [{"region": "closet", "objects": ["plug", "box"], "ordered": True}],
}


def test_a_pack_that_walls_off_its_region_from_the_objects_still_to_come_is_no_goal():
    sp = specs.parse(CLOSET, "closet")
    pack = Pack(sp, 0, "closet", (1,), leave=True, fill=True)
    s = World(*(np.repeat(np.asarray(a)[None], 2, 0).copy() for a in pack.init_state()))
    objects, placed = s.objects.astype(np.float64), s.placed.copy()
    objects[0, 0] = [3.95, 2.0, 0.0]  # across the gap, inside the closet
    objects[1, 0] = [5.6, 2.0, 0.0]  # at the back wall
    placed[:, 0] = True
    after = s._replace(objects=objects, placed=placed, robot=np.tile([2.5, 2.0, 0.0], (2, 1)))
    # the room test finds space for the box either way; only the carrying motion tells them apart
    assert operators.room(sp, after, (1,), "closet").all()
    assert pack.can_fill(after).tolist() == [False, True]
    assert pack.is_goal(after).tolist() == [False, True]


def test_a_clearing_that_boxes_the_robot_in_away_from_its_object_is_no_goal():
    sp = specs.parse(CLOSET, "closet")
    clear = Fetching(sp, target="box", region="floor", movable=[], fetch=False, reachable=True)
    s = World(*(np.repeat(np.asarray(a)[None], 2, 0).copy() for a in clear.init_state()))
    objects, robot = s.objects.astype(np.float64), s.robot.astype(np.float64)
    objects[:, 0] = [3.95, 2.0, 0.0]  # the plug across the closet's gap
    robot[0] = [5.5, 2.0, 0.0]  # shut in the closet
    boxed = s._replace(objects=objects, robot=robot)
    assert (clear.obstacles_remaining(boxed) == 0).all()
    assert clear.is_goal(boxed).tolist() == [False, True]


@pytest.mark.slow
def test_sequence_search_solves_the_chain_and_clears_past_grasps_that_lead_nowhere():
    # each search ends at its first goal, as the spec configs' sequence method runs them
    sp = specs.load("configs/problems/lookahead.toml")
    out = chain.solve(sp, lambda p, b, s: sequence_search.search(p, b, seed=s, stop_at_goal=True), 700, seed=1)
    assert out.status == "solved", out.failure
    assert out.operations == ["pick(b1)", "place(b1, shelf)", "pick(b2)", "place(b2, shelf)"]
    # the first clearing subproblem of two_regions_blocked: its first feasible picks leave the obstacle
    # in a grasp that no store placement is reachable from; sequence search kept drawing placements after
    # them (0 feasible in 1000 evaluations) until such prefixes became dead ends
    sp = specs.load("configs/problems/two_regions_blocked.toml")
    base = GTAMP(sp)
    world = World(*(np.asarray(a) for a in base.init_state()))
    clear = next(p for sub in decompose(sp) if (p := subproblem(sub, world, base, "store", set())) is not None)
    res = sequence_search.search(clear, 1000, seed=1, stop_at_goal=True)
    assert res.status == "goal"


@pytest.mark.slow
def test_a_region_too_small_for_both_objects_fails_in_the_first_pack_and_says_why():
    sp = specs.load("configs/problems/lookahead.toml")
    shelf = dataclasses.replace(sp.regions["shelf"], hi=(4.3, 3.0))  # 1.1 m: 0.4 + 0.8 m (+ clearance) never fit
    out = chain.solve(dataclasses.replace(sp, regions={**sp.regions, "shelf": shelf}), _search, 300, seed=0)
    assert out.status == "failed" and out.failure.startswith("pack(b1, shelf):")
    assert "left no room for b2" in out.failure
    assert out.subproblems[-1]["name"] == "pack(b1, shelf)"


def test_an_object_walled_in_fails_in_its_clearing_subproblem_and_names_it():
    sp = specs.load("configs/problems/lookahead.toml")
    x, y = sp.objects[0].pose[:2]
    cage = [
        specs.Wall(f"cage{i}", c, s)
        for i, (c, s) in enumerate(
            [
                ((x - 0.35, y), (0.1, 0.8, 0.5)),
                ((x + 0.35, y), (0.1, 0.8, 0.5)),
                ((x, y - 0.35), (0.8, 0.1, 0.5)),
                ((x, y + 0.35), (0.8, 0.1, 0.5)),
            ]
        )
    ]
    out = chain.solve(dataclasses.replace(sp, walls=sp.walls + tuple(cage)), _search, 300, seed=0)
    assert out.status == "failed"
    assert out.failure.startswith("clear-reach(b1): ") and "no path to 'b1'" in out.failure
    assert [r["status"] for r in out.subproblems] == ["failed"]


def _voot_to_goal(problem, budget, seed):
    return voot.search(problem, budget, seed=seed, batch=8, stop_at_goal=True)


@pytest.mark.slow
def test_an_object_left_no_room_sends_the_chain_back_to_the_object_packed_before_it():
    # placed greedily, seed 5's first box leaves no pose on the shelf for the second: the chain goes
    # back, packs the first box again with a fresh seed, and then both fit
    sp = specs.load("configs/problems/lookahead.toml")
    stuck = chain.solve(sp, _voot_to_goal, 2000, seed=5, lookahead=False, backtrack=0)
    assert stuck.status == "failed" and stuck.failure.startswith("clear-place(b2, shelf): no placement fits")
    out = chain.solve(sp, _voot_to_goal, 2000, seed=5, lookahead=False)
    assert out.status == "solved", out.failure
    assert out.backtracks == 1
    searched = [r["name"] for r in out.subproblems if r["status"] != "skipped: nothing in the way"]
    assert searched == ["pack(b1, shelf)", "clear-place(b2, shelf)", "pack(b1, shelf)", "pack(b2, shelf)"]
    assert [r.get("backtracked", False) for r in out.subproblems if r["name"] == "clear-place(b2, shelf)"] == [
        True,
        False,
    ]
    assert out.operations == ["pick(b1)", "place(b1, shelf)", "pick(b2)", "place(b2, shelf)"]
    assert len(out.history) == sum(r["simulations"] for r in out.subproblems)  # the first try stays counted
    whole = GTAMP(sp, skeleton=out.skeleton)
    steps = whole.replay(out.plan)
    assert all(bool(t.feasible[0]) for t in steps) and bool(whole.is_goal(steps[-1].state)[0])
    with pytest.raises(ValueError, match="backtrack: must be an integer >= 0"):
        chain.solve(sp, _voot_to_goal, 10, backtrack=-1)


def test_a_failure_before_the_chain_got_past_the_last_one_goes_one_object_further_back():
    # a region's objects a, b, c, d taken in turn; saves 0-3 are the chain before each
    assert chain._back(4, 0, 0) == (2, 4, 1)  # d fails: back to c
    assert chain._back(4, 4, 1) == (1, 4, 2)  # d fails again: back to b
    assert chain._back(3, 4, 2) == (0, 4, 3)  # c fails before d was reached again: back to a
    assert chain._back(2, 4, 3) == (0, 4, 4)  # no further than the region's first object
    assert chain._back(5, 4, 4) == (3, 5, 1)  # past d, e fails: one object back again


def test_the_bound_counts_an_obstacle_only_where_every_motion_must_cross_it():
    sp = specs.load("configs/problems/doorway.toml")
    b = bound.lower_bound(sp)
    assert (b.operations, b.task_objects, b.necessary) == (6, 2, ("crate",))
    # out of the doorway, the crate blocks nothing
    aside = tuple(dataclasses.replace(o, pose=(0.4, 0.4, 0.0)) if o.name == "crate" else o for o in sp.objects)
    assert bound.lower_bound(dataclasses.replace(sp, objects=aside)).operations == 4


def test_a_detour_around_an_obstacle_wins_over_moving_it():
    sp = specs.load("configs/problems/three_regions.toml")
    base = GTAMP(sp)
    world = World(*(np.asarray(a) for a in base.init_state()))
    crossed = []
    for detour in (False, True):
        reach = Fetching(sp, target="k1", region="store", fetch=False, approach=APPROACH, init=world, share=base)
        rng = np.random.default_rng(0)
        path, local = placing_path(base, world, sp.index("k1"), "kitchen", reach, rng, detour, DETOUR_CANDIDATES)
        hit = reach.crossing(world.objects, reach.swept(path, (sp.index("k1"), local))) & reach.movable
        crossed.append([sp.objects[i].name for i in np.flatnonzero(hit)])
    assert crossed[0] and "crate" in crossed[0]  # the shortest motion goes through the crate (and p1)
    assert crossed[1] == []


@pytest.mark.slow
def test_the_doorway_comes_out_at_its_known_fewest_operations_and_the_plain_chain_above_it():
    sp = specs.load("configs/problems/doorway.toml")
    for seed in (1,):
        out = chain.solve(sp, _voot_to_goal, 1000, seed=seed, bound=True)
        assert out.status == "solved", out.failure
        assert out.operations == [
            "pick(crate)",
            "place(crate, store)",
            "pick(t1)",
            "place(t1, room)",
            "pick(t2)",
            "place(t2, room)",
        ]
        assert (out.bound.operations, out.gap) == (6, 0)
    plain = chain.solve(sp, _voot_to_goal, 1000, seed=1, fewest_operations=False)
    assert plain.status == "solved" and plain.num_operations >= 8  # t2 first: t1 parked and fetched again


@pytest.mark.slow
def test_no_obstacle_is_parked_where_a_later_motion_passes_or_in_an_open_key_region():
    sp = specs.load("configs/problems/doorway.toml")
    for seed in range(2):
        instance = fetching.moved(sp, "t2", seed + 1, shift=0.1, turn=0.3)
        out = chain.solve(instance, _voot_to_goal, 1000, seed=seed)
        assert out.status == "solved", out.failure
        base = GTAMP(instance)
        world = World(*(np.asarray(a) for a in base.init_state()))
        volumes = chain._volumes(base, world, "store", seed)
        whole = GTAMP(instance, skeleton=out.skeleton)
        steps = whole.replay(out.plan)
        half = np.array([o.size[:2] for o in instance.objects]) / 2
        packed = []
        for op, step in zip(out.skeleton, steps, strict=True):
            obj = op.objects[0]
            name = instance.objects[obj].name
            if op.kind == "place" and name in instance.obstacles:
                pose = np.asarray(step.state.objects[0, obj], np.float64)
                quad = specs.corners(pose[:2], pose[2], half[obj])[None]
                later = np.concatenate([v for n, v in volumes.items() if n not in packed])
                assert not specs.overlap(quad[:, None], later[None]).any(), (seed, name, pose)
                assert not instance.regions["room"].contains(quad)[0]
            elif op.kind == "place":
                packed.append(name)


@pytest.mark.slow
def test_a_clear_place_whose_small_sample_of_placements_has_no_motion_tries_the_wider_one():
    # the world of warehouse_shared (sequence search, seed 5) before clear-place(n3, north): the motions
    # into the north room that its pack's fill test found lie outside the 32 placements × 8 grasps of a
    # detour's sample, inside the plain chain's 128 × 8
    sp = specs.load("configs/problems/warehouse_shared.toml")
    base = GTAMP(sp, roadmap={"per_object": chain.PER_OBJECT})
    data = np.load("tests/envs/data/warehouse_shared_n3.npz")
    world = World(*(data[f] for f in World._fields))
    done = {"n1", "n2"}
    n3 = sp.index("n3")
    reach = Fetching(  # as `subproblem` builds it
        sp,
        approach=APPROACH,
        target="n3",
        region="store",
        movable=decompose_module._movable(sp, world, n3),
        keep_clear=decompose_module._open_regions(sp, done),
        keep_out=data["keep_out"],
        fetch=False,
        reachable=True,
        init=world,
        share=base,
    )
    with pytest.raises(Unsolvable, match="no motion carries it into north"):
        placing_path(base, world, n3, "north", reach, np.random.default_rng(12), True, DETOUR_CANDIDATES)
    path, _ = placing_path(base, world, n3, "north", reach, np.random.default_rng(12), True, PLACE_CANDIDATES)
    assert len(path) > 1
    sub = Subproblem("clear-place", "n3", "north", ())
    # where it raised, the subproblem now takes the wider sample's motion, which crosses no movable object
    assert (
        subproblem(sub, world, base, "store", done, seed=12, detour=True, keep_out=data["keep_out"], leave=True) is None
    )
