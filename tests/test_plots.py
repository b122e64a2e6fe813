import numpy as np

from experiments import plots


def test_runs_that_stopped_at_their_goal_hold_their_best_on_the_common_axis(tmp_path):
    rows = [
        {"method": "voot", "curve_at": [1, 2, 4], "history": [-1.0, 2.0, 3.0]},  # stopped at its goal after 4
        {"method": "voot", "curve_at": [1, 2, 4, 8, 16], "history": [0.0, 1.0, 1.0, 2.5, 4.0]},
        {"method": "voot", "curve_at": [2, 16], "history": [5.0, 6.0]},  # nothing before its first point
    ]
    x, hist = plots.aligned(rows)
    np.testing.assert_array_equal(x, [1, 2, 4, 8, 16])
    np.testing.assert_array_equal(hist[0], [-1.0, 2.0, 3.0, 3.0, 3.0])
    np.testing.assert_array_equal(hist[1], [0.0, 1.0, 1.0, 2.5, 4.0])
    np.testing.assert_array_equal(hist[2], [-np.inf, 5.0, 5.0, 5.0, 6.0])
    plots.best_so_far(rows, tmp_path / "curve.png", title="stopped early")
    assert (tmp_path / "curve.png").stat().st_size > 1000


def test_the_report_names_robot_domains_by_their_problem():
    from experiments.report import _problem

    assert _problem({"problem": {"domain": "packing", "discount": 0.98}}) == "packing (reference)"
    assert _problem({"problem": {"domain": "packing", "layout": "tight"}}) == "packing (tight)"
    assert _problem({"problem": {"domain": "fetching", "spec": "configs/problems/fetch_house.toml"}}) == (
        "fetching (fetch_house)"
    )
    assert _problem({"problem": {"domain": "synthetic", "objective": "griewank", "dim": 10, "horizon": 20}}) == (
        "griewank-10, horizon 20"
    )
