"""Result cells: the mean and interval of the finite values, and a count of those left out."""

from pathlib import Path

import numpy as np
import pytest

from experiments import results


def test_a_cell_counts_what_it_leaves_out():
    assert results.cell([1.0, 2.0, 3.0]) == f"2 ± {results.fmt(results.mean_ci([1.0, 2.0, 3.0])[1])}"
    with_bad = results.cell([1.0, 2.0, 3.0, np.nan, -np.inf])
    assert with_bad.startswith("2 ± ") and with_bad.endswith("(2 non-finite left out)")
    assert results.cell([5.0]) == "5 ± 0"
    assert results.cell([np.nan]) == "-inf ± 0 (1 non-finite left out)"


def test_the_interval_is_students_t():
    mean, half = results.mean_ci([1.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(12.706, rel=1e-3)  # t(0.975, 1) · std / √2, std = √2


def test_a_table_refuses_rows_from_an_uncommitted_tree_or_with_no_commit():
    from experiments import bench_specs

    rows = results.read(Path(__file__).resolve().parent.parent / "benchmarks" / "specs" / "runs.jsonl")
    assert results.committed(rows, "specs") == rows
    for loose in ({**rows[0], "commit": "abc1234+dirty"}, {k: v for k, v in rows[0].items() if k != "commit"}):
        with pytest.raises(ValueError, match=r"specs: 1 of 240 rows come from uncommitted trees or name no commit"):
            bench_specs.summarise([loose, *rows[1:]], "")
