"""Sweeps: settings, stable keys, atomic results, resuming after a kill, Ray, and the report."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiments import report, sweep
from experiments.config import ConfigError

BASE = """
kind = "blackbox"
name = "{name}"
budget = {budget}
seeds = {seeds}
output_dir = "{out}"

[objective]
name = "griewank"
dim = 3

[[methods]]
method = "voo"

[[methods]]
method = "uniform"

[sweep]
workers = {workers}

[sweep.params]
"methods.0.options.omega" = [0.2, 0.5]
"""


def config(tmp_path, name="s", budget=60, seeds=2, workers=2, extra=""):
    path = tmp_path / f"{name}.toml"
    path.write_text(
        BASE.format(name=name, budget=budget, seeds=seeds, out=tmp_path / "results", workers=workers) + extra
    )
    return path


def gtamp(*args, **kw):
    return subprocess.run([sys.executable, "-m", "experiments.cli", *args], capture_output=True, text=True, **kw)


def raw(path):
    from experiments.config import read

    return read(path)


def test_grid_settings_keys_and_shared_runs(tmp_path):
    jobs, _ = sweep.jobs(raw(config(tmp_path)))
    # 2 ω × voo × 2 seeds, and uniform's runs shared by both ω settings: 4 + 2
    assert len(jobs) == 6 and len({j.key for j in jobs}) == 6
    assert {j.method for j in jobs} == {"voo", "uniform"}
    assert all(j.setting == {} for j in jobs if j.method == "uniform")
    again, _ = sweep.jobs(raw(config(tmp_path)))
    assert [j.key for j in again] == [j.key for j in jobs]  # stable across processes: a hash, not an id


def test_random_settings_are_reproducible_and_in_range():
    spec = {
        "mode": "random",
        "samples": 20,
        "seed": 3,
        "params": {
            "budget": {"low": 10, "high": 100, "int": True},
            "x": {"low": 1e-3, "high": 1.0, "log": True},
            "c": ["a", "b"],
        },
    }
    a, b = sweep.settings(spec), sweep.settings(spec)
    assert a == b and len(a) == 20
    assert all(10 <= s["budget"] <= 100 and isinstance(s["budget"], int) and 1e-3 <= s["x"] <= 1 for s in a)
    assert {s["c"] for s in a} == {"a", "b"}


OMEGA = '"methods.0.options.omega" = [0.2, 0.5]'


@pytest.mark.parametrize(
    "old, new, message",
    [
        (OMEGA, '"methods.0.options.omega" = []', r"sweep\.params\.methods\.0\.options\.omega: empty list"),
        (OMEGA, '"objective.dimm" = [2, 3]', r"objective\.dimm: unknown key"),
        (OMEGA, '"methods.5.options.omega" = [0.2]', r"methods\.5 is not an index"),
        (OMEGA, '"methods.0.options.omega" = [7.0]', r"omega must be a probability"),
        ("[sweep]", '[sweep]\nmode = "lattice"', r"sweep\.mode: must be 'grid' or 'random'"),
        ("[sweep]", '[sweep]\nmode = "random"', r"sweep\.samples: random mode needs"),
        (OMEGA, '"budget" = {low = 5, high = 50}', r"ranges need mode = \"random\""),
        (OMEGA, "", r"sweep\.params: give at least one key"),
    ],
)
def test_bad_sweep_specs_fail_naming_the_key(tmp_path, old, new, message):
    data = __import__("tomllib").loads(config(tmp_path).read_text().replace(old, new))
    with pytest.raises(ConfigError, match=message):
        sweep.jobs(data)


def rows(folder):
    return {p.stem: json.loads(p.read_text()) for p in sorted(Path(folder).glob("*.json"))}


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_killed_sweep_loses_nothing_and_resumes(tmp_path):
    path = config(tmp_path, name="k", budget=400, seeds=4, workers=1)
    folder = tmp_path / "results" / "k" / "runs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiments.cli", "sweep", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    while proc.poll() is None and len(list(folder.glob("*.json"))) < 3:  # however slow the machine
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, mid-sweep
    proc.wait()
    kept = rows(folder)  # every file there parses: none half-written
    assert 3 <= len(kept) < 12
    again = gtamp("sweep", str(path), "--quiet")
    assert again.returncode == 0, again.stderr
    assert f"12 runs, {len(kept)} finished before, {12 - len(kept)} to run" in again.stdout
    final = rows(folder)
    assert len(final) == 12 and all(final[k] == v for k, v in kept.items())
    assert not list(folder.glob(".*"))  # no temporary files left
    # a corrupt file and a file holding another run are named and run again
    (folder / f"{next(iter(final))}.json").write_text('{"key": "trunc')
    other = list(final)[1]
    (folder / f"{other}.json").write_text(json.dumps({**final[list(final)[2]]}))
    third = gtamp("sweep", str(path), "--quiet")
    assert "is corrupt" in third.stderr and "holds another run" in third.stderr
    assert "10 finished before, 2 to run" in third.stdout
    assert rows(folder)[other]["best_y"] == final[other]["best_y"]  # same seed, same number


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_ray_gives_the_local_numbers(tmp_path, needs_extra):
    needs_extra("ray")
    local, remote = config(tmp_path, name="local"), config(tmp_path, name="remote")
    assert gtamp("sweep", str(local), "--quiet").returncode == 0
    proc = gtamp("sweep", str(remote), "--ray", "--quiet")
    assert proc.returncode == 0, proc.stderr
    a, b = rows(tmp_path / "results/local/runs"), rows(tmp_path / "results/remote/runs")
    assert len(a) == 6

    def by(rs):
        return {(r["method"], r["seed"], json.dumps(r["setting"])): (r["best_y"], r["history"]) for r in rs.values()}

    assert by(a) == by(b)


@pytest.mark.slow
def test_without_ray_the_flag_says_how_to_install_it(tmp_path):
    code = (
        "import sys; sys.modules['ray'] = None; from experiments.cli import main; "
        f"sys.exit(main(['sweep', {str(config(tmp_path))!r}, '--ray']))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 2 and "Ray is not installed" in proc.stderr and 'pip install -e ".[ray]"' in proc.stderr


@pytest.mark.slow
def test_the_report_aggregates_a_partial_results_folder(tmp_path):
    folder = tmp_path / "res"
    (folder / "a" / "runs").mkdir(parents=True)

    def row(method, seed, omega, y):
        return {
            "method": method,
            "seed": seed,
            "objective": "griewank",
            "dim": 3,
            "best_y": y,
            "history": [y - 1, y],
            "setting": {"omega": omega} if omega is not None else {},
        }

    for i, (m, s, o, y) in enumerate(
        [("voo", 0, 0.2, -1.0), ("voo", 1, 0.2, -3.0), ("voo", 0, 0.5, -0.5), ("uniform", 0, None, -9.0)]
    ):
        (folder / "a" / "runs" / f"r{i}.json").write_text(json.dumps(row(m, s, o, y)))
    (folder / "a" / "runs" / "broken.json").write_text("{")
    (folder / "b").mkdir()
    (folder / "b" / "runs.jsonl").write_text(
        json.dumps(
            {
                "method": "voot",
                "seed": 0,
                "best_return": 5.0,
                "history": [1.0, 5.0],
                "curve_at": [1, 2],
                "problem": {"domain": "gtamp", "spec": "x/two_rooms.toml"},
            }
        )
        + "\n"
    )
    warned = []
    got = report.collect(folder, warned.append)
    assert len(got) == 5 and len(warned) == 1 and "broken.json" in warned[0]
    text, panels = report.render(got)
    assert "| griewank-3 | voo | omega=0.2 | 2 | -2 ± 12.71 |" in text
    assert "| griewank-3 | voo | omega=0.5 | 1 | -0.5 ± 0 |" in text
    assert "| griewank-3 | voo | omega=0.5 | -0.5 ± 0 |" in text.split("Best setting")[1]
    assert [p for p, _ in panels] == ["griewank-3", "two_rooms"]
    proc = gtamp("report", str(folder))
    assert proc.returncode == 0 and "broken.json" in proc.stderr
    assert (folder / "report.md").read_text().startswith("| problem |") and (
        folder / "report.png"
    ).stat().st_size > 1000
    assert gtamp("report", str(tmp_path / "nothing")).returncode == 2
