"""Numbers in the README and in benchmarks/RESULTS.md are what the benchmark scripts compute from the
committed rows: a section written again from its rows is the committed one, and the README's cells
quote it."""

import re
from pathlib import Path

import numpy as np
import pytest

from experiments import bench_bbob, bench_specs, results

ROOT = Path(__file__).resolve().parent.parent
RESULTS = (ROOT / "benchmarks" / "RESULTS.md").read_text()
README = (ROOT / "README.md").read_text()


def section(name: str) -> str:
    match = re.search(
        rf"<!-- {re.escape(name)}:start -->\n## {re.escape(name)}\n\n(.*?)\n<!-- {re.escape(name)}:end -->",
        RESULTS,
        re.S,
    )
    assert match, f"no {name} section in RESULTS.md"
    return match.group(1)


def tables(text: str) -> list[str]:
    lines = [line for line in text.splitlines() if line.startswith("|")]
    assert len(lines) > 2, "no table to compare"
    return lines


@pytest.fixture(scope="module")
def bbob_rows():
    return results.read(ROOT / "benchmarks" / "bbob" / "runs.jsonl")


def test_the_bbob_section_is_its_rows_summarised(bbob_rows, tmp_path):
    written = tmp_path / "RESULTS.md"
    bench_bbob._from_rows(ROOT / "benchmarks" / "bbob", written, "bbob")
    assert tables(written.read_text()) == tables(section("bbob"))


def test_the_readmes_bbob_cells_are_the_rows_means(bbob_rows):
    row = next(line for line in README.splitlines() if line.startswith("| COCO BBOB"))

    def means(method: str, without_f5: bool) -> str:
        cells = []
        for d in (2, 5, 10, 20):
            mine = [r for r in bbob_rows if r["method"] == method and r["dim"] == d]
            cells.append(np.mean([r["targets_100d"] for r in mine if not (without_f5 and r["function"] == 5)]))
        return ", ".join(f"{c:.3f}" for c in cells)

    for method in ("voo", "ngopt", "pycma"):
        assert means(method, False) in row and means(method, True) in row, method


def test_the_spec_bounds_table_is_the_rows_and_the_specs_bounds():
    rows = results.read(ROOT / "benchmarks" / "specs" / "runs.jsonl")
    assert tables(bench_specs.bounds_table(rows, "")) == tables(section("spec bounds"))
