import numpy as np
import pytest
from toy_problems import Needle, Plateau, Sliver, TwoStep, Unpadded, Vee

from envs.synthetic import Synthetic
from gtamp_jax import sequence_search, voot


@pytest.mark.slow
def test_finds_the_two_depth_optimum():
    res = sequence_search.search(TwoStep(), 600, seed=0)
    assert res.status == "goal" and res.best_return > 1.95
    k0, k1 = res.best_plan
    np.testing.assert_allclose(k0, [0.3, 0.8], atol=0.22)
    np.testing.assert_allclose(k1, 1.0 - k0, atol=0.22)
    assert np.all(np.diff(res.history) >= 0) and res.num_evaluations == 600


@pytest.mark.slow
def test_a_true_lipschitz_bound_certifies_the_optimum():
    res = sequence_search.search(Vee(), 400, seed=0, lam=1.0, lam_units="absolute", tolerance=0.01, batch=1)
    assert res.certificate is not None and 0 <= res.certificate <= 0.01
    assert res.best_return >= -0.01 and res.num_evaluations < 400
    assert (
        res.evaluations[-1] == res.num_evaluations and res.evaluations[res.num_evaluations - 1] == res.num_evaluations
    )
    plain = sequence_search.search(Vee(), 50, seed=0, use_radius=False)  # no bound on unexplored cells
    assert plain.certificate is None and plain.num_evaluations == 50


def test_no_certificate_where_the_bound_may_not_hold():
    mc = sequence_search.search(
        Vee(), 400, seed=0, lam=1.0, lam_units="absolute", tolerance=0.01, batch=1, exact_max_dim=0
    )
    assert mc.num_evaluations < 400 and mc.certificate is None  # stopped, but Monte-Carlo radii underestimate a cell
    relative = sequence_search.search(Vee(), 400, seed=0, lam=1.0, tolerance=0.01, batch=1)
    assert relative.num_evaluations < 400 and relative.certificate is None  # λ in reward-range units bounds nothing


def test_a_strictly_worse_skeleton_is_pruned_and_the_budget_moves_on():
    res = sequence_search.search([TwoStep(base=-1.0), TwoStep()], 300, seed=0)
    assert res.skeleton == 1 and res.best_return > 1.5
    (pruned,) = res.pruned
    assert pruned["skeleton"] == 0 and pruned["best_bound"] < pruned["incumbent"]
    assert res.evaluations_per_skeleton[0] <= pruned["evaluations"] < 300
    assert res.evaluations_per_skeleton[1] > 250


@pytest.mark.slow
def test_plain_best_first_and_batches_still_reach_the_goal():
    for overrides in ({"use_radius": False}, {"batch": 16}):
        res = sequence_search.search(TwoStep(), 400, seed=1, **overrides)
        assert res.status == "goal" and res.best_return > 1.5


@pytest.mark.slow
def test_same_seed_same_search():
    p = Synthetic("griewank", 10, horizon=4)
    a, b = (sequence_search.search(p, 100, seed=5) for _ in range(2))
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.tree.edge_kappa[: a.tree.num_edges], b.tree.edge_kappa[: b.tree.num_edges])


def test_stop_at_goal_ends_the_search_at_its_first_goal():
    full = sequence_search.search(TwoStep(), 300, seed=0)
    first = sequence_search.search(TwoStep(), 300, seed=0, stop_at_goal=True)
    assert full.num_evaluations == 300 and first.status == "goal"
    reached = int(np.flatnonzero(full.tree.edge_goal[: full.tree.num_edges])[0])
    assert reached < first.num_evaluations <= reached + 8  # the iteration that found it, one batch of 8
    np.testing.assert_array_equal(
        first.tree.edge_kappa[: first.tree.num_edges], full.tree.edge_kappa[: first.tree.num_edges]
    )


def _first_feasible(res) -> float:
    found = np.flatnonzero(res.history > -1)
    return found[0] + 1 if found.size else np.inf


@pytest.mark.slow
def test_a_tiny_feasible_set_is_found_in_about_one_over_f_draws():
    """Every infeasible κ earns the same −1, so no bound ranks one cell above another: the radius term
    and ω must still spread the draws. 2% of the line is feasible (1/f = 50 uniform draws)."""
    width = 0.02
    firsts = [_first_feasible(sequence_search.search(Needle(width=width), 150, seed=s, batch=1)) for s in range(10)]
    assert np.mean(firsts) <= 1.5 / width and max(firsts) <= 3 / width, firsts
    radius_only = [
        _first_feasible(sequence_search.search(Needle(width=width), 150, seed=s, batch=1, omega=0.0)) for s in range(5)
    ]
    assert max(radius_only) <= 3 / width, radius_only  # the cells' radii alone do not stall either


@pytest.mark.slow
def test_a_prefix_whose_continuations_all_fail_is_left_for_its_siblings():
    """Nine first κ in ten lead where no second κ is feasible, and every failure scores the same: the
    bound alone keeps drawing after them; a dead end hands the budget back to the first step."""

    def first_goal(res) -> float:
        found = np.flatnonzero(res.history > 0.5)
        return found[0] + 1 if found.size else np.inf

    dead = [sequence_search.search(Sliver(), 600, seed=s, batch=1) for s in range(10)]
    assert all(r.status == "goal" for r in dead), [first_goal(r) for r in dead]
    t = dead[0].tree
    below = t.edge_child[t.node_edges[0, : t.node_num_edges[0]]]
    barren = below[(below >= 0) & (t.node_num_feasible[np.maximum(below, 0)] == 0)]
    # each dead branch drew its share — 16 × the one try the root needed for a feasible κ — and no more
    assert t.node_num_edges[barren].max() == 16 and len(barren) > 3
    kept = [first_goal(sequence_search.search(Sliver(), 600, seed=s, batch=1, dead_end=0)) for s in range(10)]
    assert np.mean(kept) > np.mean([first_goal(r) for r in dead]) and np.inf in kept


@pytest.mark.slow
def test_without_a_heuristic_the_search_learns_one_and_beats_a_uniform_tree():
    seq = [sequence_search.search(Unpadded(), 200, seed=s) for s in range(4)]
    assert all(r.status == "goal" for r in seq)
    uniform = [voot.search(Unpadded(), 200, seed=s, config=voot.preset("uniform-tree")).best_return for s in range(4)]
    assert np.mean([r.best_return for r in seq]) > np.mean(uniform)
    learned = sequence_search.search(TwoStep(), 300, seed=0, learn_heuristic=True, lam=1.0, lam_units="absolute")
    assert learned.status == "goal" and learned.certificate is None and not learned.pruned  # ĥ not admissible


def test_graft_extends_with_the_best_prefixs_kappa_at_that_depth():
    def copies(res) -> int:
        t = res.tree
        deep = np.flatnonzero(t.node_depth[t.edge_node[: t.num_edges]] == 1)
        return len(deep) - len(np.unique(t.edge_kappa[deep], axis=0))

    grafted = sequence_search.search(TwoStep(), 120, seed=0)
    assert copies(grafted) > 0  # fresh depth-1 nodes began with the incumbent's second κ
    assert copies(sequence_search.search(TwoStep(), 120, seed=0, graft=False)) == 0  # uniform draws never repeat


def test_the_searched_tree_carries_max_backed_up_values():
    res = sequence_search.search(TwoStep(), 120, seed=0)
    t = res.tree
    root = t.node_edges[0, : t.node_num_edges[0]]
    assert np.isclose(t.edge_q[root].max(), res.best_return, atol=1e-5)
    for e in range(t.num_edges):
        child = t.edge_child[e]
        below = t.node_edges[child, : t.node_num_edges[child]] if child >= 0 else []
        expected = t.edge_reward[e] + (t.edge_q[below].max() if len(below) else 0.0)
        assert np.isclose(t.edge_q[e], expected, atol=1e-5)


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        (([], 10), {}, "at least one problem"),
        ((TwoStep(), 10), {"lam": -1.0}, "lam must be"),
        ((TwoStep(), 0), {}, "budget must be"),
        ((TwoStep(), 10), {"batch": 0}, "batch must be"),
        ((TwoStep(), 10), {"omega": 1.5}, "omega must be a probability"),
        ((TwoStep(), 10), {"first_level": -1}, "first_level must be"),
        ((TwoStep(), 10), {"learn_heuristic": "yes"}, "learn_heuristic must be"),
        ((TwoStep(), 10), {"graft": 1}, "graft must be"),
        ((TwoStep(), 10), {"dead_end": -1}, "dead_end must be"),
        ((TwoStep(), 10), {"dead_end_scale": float("nan")}, "dead_end_scale must be"),
        ((TwoStep(), 10), {"restart": -1}, "restart must be an integer >= 0"),
    ],
)
def test_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        sequence_search.search(*args, **kwargs)


@pytest.mark.slow
def test_a_refinement_in_the_best_siblings_cell_climbs_where_the_prefixs_own_cell_fills_space():
    """Griewank-10: the radius term outweighs what siblings' values say, so splitting the chosen prefix's
    own cell spreads the draws over the box; VOO's choice (the sibling with the best return through it)
    climbs."""
    problem = Synthetic("griewank", 10, horizon=3)
    best = [sequence_search.search(problem, 300, seed=s, refine="best", first_level=1).best_return for s in range(4)]
    own = [sequence_search.search(problem, 300, seed=s, first_level=1).best_return for s in range(4)]
    assert np.mean(best) > np.mean(own) and sum(b > o for b, o in zip(best, own, strict=True)) >= 3, (best, own)


def test_refine_names_its_choices():
    with pytest.raises(ValueError, match="refine must be 'own' or 'best'"):
        sequence_search.search(Vee(), 10, refine="bestest")


@pytest.mark.slow
def test_a_climb_that_stopped_rising_restarts_from_uniform_draws_and_finds_the_other_basin():
    """Plateau: VOO's climb that reaches a's flat top stays there (nothing in b's basin scores higher),
    and only ω's uniform draws can hit b's feasible disc; restarting after 30 κ without a rise gives
    each new climb another chance to start in b's basin (a run ends at its goal: the goal is what is read)."""
    runs = {
        r: [
            sequence_search.search(
                Plateau(), 600, seed=s, batch=1, refine="best", first_level=1, restart=r, stop_at_goal=True
            )
            for s in range(8)
        ]
        for r in (0, 30)
    }
    goals = {r: sum(x.status == "goal" for x in res) for r, res in runs.items()}
    assert goals[30] == 8 and goals[0] <= 4, goals
