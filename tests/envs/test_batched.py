"""One evaluation of a whole batch: the transitions and reasons a batch gets are each row's alone, and a κ
that a cheaper test rejects never reaches the roadmap."""

from pathlib import Path

import jax
import numpy as np
import pytest

from envs.fetching import Fetching
from envs.gtamp import GTAMP
from envs.operators import World
from envs.packing import Packing
from envs.spec import load
from gtamp_jax import voot

ROOT = Path(__file__).resolve().parents[2]
DOMAINS = {
    "packing": lambda: Packing(),
    "fetching": lambda: Fetching(load(ROOT / "configs/problems/fetch_house.toml"), forbidden=("east",)),
    "spec": lambda: GTAMP(load(ROOT / "configs/problems/two_regions_blocked.toml")),
}


def recorded(make, budget: int, batch: int) -> list[tuple]:
    """The batches a short VOOT search hands its problem's host batch, as (states, depth, κ)."""
    problem, batches = make(), []
    step = problem.step_batch

    def record(state, depth, kappa):
        batches.append(jax.tree.map(np.copy, (state, depth, kappa)))
        return step(state, depth, kappa)

    problem.step_batch = record
    voot.search(problem, budget, seed=3, batch=batch)
    return batches


@pytest.mark.slow
@pytest.mark.parametrize("domain", sorted(DOMAINS))
def test_a_batch_gets_row_for_row_what_each_row_gets_alone(domain):
    """Each recorded batch evaluated whole by one fresh problem and row by row by another (their caches
    filled in other orders): the same transitions and the same reasons, infeasible rows included."""
    batches = recorded(DOMAINS[domain], 24, 8)
    whole, alone = DOMAINS[domain](), DOMAINS[domain]()
    reasons = set()
    for state, depth, kappa in batches:
        got, why = whole.explain(World(*state), depth, kappa)
        for i in range(len(depth)):
            one, one_why = alone.explain(World(*(a[i : i + 1] for a in state)), depth[i : i + 1], kappa[i : i + 1])
            for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(one), strict=True):
                np.testing.assert_array_equal(np.asarray(a)[i], np.asarray(b)[0])
            assert why[i] == one_why[0]
            reasons.add(why[i])
    assert "" in reasons and len(reasons) > 1, reasons  # feasible rows and infeasible ones, with their reasons


def test_a_kappa_a_cheaper_test_rejects_never_reaches_the_roadmap():
    """Placements outside the region or onto another box (geometry), or with the base on a wall (its end
    configuration), ask the roadmap for no motion; the rest ask for one per step."""
    problem = GTAMP(load(ROOT / "configs/problems/two_rooms.toml"))
    s0 = jax.tree.map(lambda a: np.asarray(a)[None], problem.init_state())
    pick = problem.step_batch(s0, np.zeros(1, np.int32), np.tile(problem.pick_kappa, (1, 1)).astype(np.float32))
    assert pick.feasible[0]
    rng = np.random.default_rng(0)
    box = problem.space(1)
    kappa = (box.lo + rng.random((64, 3)) * (box.hi - box.lo)).astype(np.float32)
    kappa = np.concatenate([kappa, np.array([[box.hi[0] + 5.0, box.lo[1], 0.0]], np.float32)])  # outside the region
    n = len(kappa)
    state = jax.tree.map(lambda a: np.repeat(np.asarray(a), n, 0), pick.state)
    before = problem.roadmap.num_queries
    out, why = problem.explain(World(*state), np.ones(n, np.int32), np.pad(kappa, ((0, 0), (0, problem.kappa_dim - 3))))
    cheap = np.isin(why, ["geometry", "end configuration"])
    assert cheap.sum() >= 5 and (~cheap).sum() >= 5 and why[-1] == "geometry"
    assert problem.roadmap.num_queries - before == (~cheap).sum()  # a place has one motion
    np.testing.assert_array_equal(out.feasible, why == "")
