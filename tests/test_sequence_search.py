import numpy as np
import pytest
from toy_problems import TwoStep, Vee

from envs.synthetic import Synthetic
from gtamp_jax import sequence_search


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


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        (([], 10), {}, "at least one problem"),
        ((TwoStep(), 10), {"lam": -1.0}, "lam must be"),
        ((TwoStep(), 0), {}, "budget must be"),
        ((TwoStep(), 10), {"batch": 0}, "batch must be"),
    ],
)
def test_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        sequence_search.search(*args, **kwargs)
