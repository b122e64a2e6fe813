"""A spec solved subproblem by subproblem: the decomposition, look-ahead placement, failures that say why."""

import dataclasses

import numpy as np
import pytest

from envs import chain, operators
from envs import spec as specs
from envs.decompose import decompose, subproblem
from envs.gtamp import GTAMP
from envs.operators import World
from gtamp_jax import sequence_search, voot

pytestmark = pytest.mark.timeout(600)


def _search(problem, budget, seed):
    return voot.search(problem, budget, seed=seed, batch=8)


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


@pytest.mark.slow
def test_sequence_search_solves_the_chain_and_clears_past_grasps_that_lead_nowhere():
    sp = specs.load("configs/problems/lookahead.toml")
    out = chain.solve(sp, lambda p, b, s: sequence_search.search(p, b, seed=s), 700, seed=1)
    assert out.status == "solved", out.failure
    assert out.operations == ["pick(b1)", "place(b1, shelf)", "pick(b2)", "place(b2, shelf)"]
    # the first clearing subproblem of two_regions_blocked: its first feasible picks leave the obstacle
    # in a grasp that no store placement is reachable from; sequence search kept drawing placements after
    # them (0 feasible in 1000 evaluations) until such prefixes became dead ends
    sp = specs.load("configs/problems/two_regions_blocked.toml")
    base = GTAMP(sp)
    world = World(*(np.asarray(a) for a in base.init_state()))
    clear = next(p for sub in decompose(sp) if (p := subproblem(sub, world, base, "store", set())) is not None)
    res = sequence_search.search(clear, 1000, seed=1)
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
