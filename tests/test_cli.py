import json
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import cli

TINY = """
kind = "blackbox"
name = "tiny"
budget = 24
seeds = 2
output_dir = "{out}"

[objective]
name = "rastrigin"
dim = 2

[[methods]]
method = "voo"

[[methods]]
label = "voo-greedy"
method = "voo"
options = {{ omega = 0.0 }}

[[methods]]
method = "cmaes"
"""


def gtamp(*args, cwd):
    """`gtamp ARGS` as its own process: the entry point, exit code and streams a user sees."""
    return subprocess.run([sys.executable, "-m", "experiments.cli", *args], capture_output=True, text=True, cwd=cwd)


def gtamp_here(capsys, *args) -> tuple[int, str, str]:
    """`gtamp ARGS` in this process, so that it shares the suite's compiled functions: (exit code,
    stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as exit:
        code = exit.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_run_writes_results_plot_and_summary(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY.format(out=tmp_path / "results"))
    proc = gtamp("run", str(cfg), "--quiet", "budget=30", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "| voo-greedy | 2 |" in proc.stdout and "| cmaes | 2 |" in proc.stdout
    assert "| method | runs | final best (mean ± 95% CI) | wall s/run | compiles (s) |" in proc.stdout
    rows = [json.loads(line) for line in (tmp_path / "results/tiny/runs.jsonl").read_text().splitlines()]
    assert len(rows) == 6
    assert {r["method"] for r in rows} == {"voo", "voo-greedy", "cmaes"}
    assert all(len(r["history"]) == 30 and r["config"]["budget"] == 30 for r in rows)
    assert sum(r["num_compiles"] for r in rows if r["method"] == "voo") > 0  # a fresh process compiles
    assert rows[0]["versions"]["jax"] == "0.10.2"
    assert (tmp_path / "results/tiny/best_so_far.png").stat().st_size > 1000
    assert not list((tmp_path / "results/tiny").glob(".*tmp"))


@pytest.mark.parametrize(
    "edit, message",
    [
        (("budget = 24", "budget = 24\nbugdet = 3"), "bugdet: unknown key"),
        (("budget = 24", 'budget = "many"'), "budget: expected an integer, got 'many'"),
        (("budget = 24", "budget = 0"), "budget: must be an integer >= 1, got 0"),
        (('name = "rastrigin"', 'name = "sphere"'), "objective.name: unknown objective 'sphere'"),
        (("options = { omega = 0.0 }", "options = { omega = 3.0 }"), "methods[1].options: VOO: omega must be"),
        (('method = "cmaes"', 'method = "bfgs"'), "methods[2].method: unknown 'bfgs'"),
        (('kind = "blackbox"', 'kind = "poker"'), "kind: must be one of 'blackbox', 'planning'"),
    ],
)
def test_a_malformed_config_exits_with_one_line_naming_the_key(tmp_path, capsys, edit, message):
    cfg = tmp_path / "bad.toml"
    assert edit[0] in TINY.format(out=tmp_path), edit
    cfg.write_text(TINY.format(out=tmp_path).replace(*edit))
    code, _, err = gtamp_here(capsys, "run", cfg)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert not (tmp_path / "tiny").exists()


@pytest.mark.slow
def test_a_malformed_config_prints_one_line_and_no_traceback_from_the_command(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(TINY.format(out=tmp_path).replace("budget = 24", "budget = 24\nbugdet = 3"))
    proc = gtamp("run", str(cfg), cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("gtamp: config error: bugdet: unknown key (did you mean 'budget'?); allowed: ")
    assert "Traceback" not in proc.stderr


def test_bad_override_and_missing_file(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY.format(out=tmp_path))
    code, _, err = gtamp_here(capsys, "run", cfg, "budget")
    assert code == 2 and "expected key=value" in err
    code, _, err = gtamp_here(capsys, "run", tmp_path / "none.toml")
    assert code == 2 and "no such file" in err
    (tmp_path / "broken.toml").write_text("budget = [")
    code, _, err = gtamp_here(capsys, "run", tmp_path / "broken.toml")
    assert code == 2 and "not valid TOML" in err


PLANNING = """
kind = "planning"
name = "tiny-plan"
budget = 40
seeds = 2
output_dir = "{out}"
save_trees = true

[problem]
domain = "synthetic"
objective = "griewank"
dim = 3
horizon = 3

[[methods]]
label = "voot"
options = {{ batch = 4 }}

[[methods]]
label = "pw-uct"
preset = "pw-uct"
options = {{ c = 0.1 }}

[[methods]]
label = "sequence"
planner = "sequence"
options = {{ batch = 4 }}
"""


@pytest.mark.slow
def test_planning_run_writes_results_trees_and_summary(tmp_path, capsys):
    cfg = tmp_path / "plan.toml"
    cfg.write_text(PLANNING.format(out=tmp_path / "results"))
    code, out, err = gtamp_here(capsys, "run", cfg, "--quiet")
    assert code == 0, err
    assert "| voot | 2 |" in out and "| pw-uct | 2 |" in out and "| sequence | 2 |" in out
    out = tmp_path / "results/tiny-plan"
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert len(rows) == 6 and all(r["curve_at"][-1] == 40 and len(r["curve_at"]) == len(r["history"]) for r in rows)
    synthetic = {"domain": "synthetic", "objective": "griewank", "dim": 3, "horizon": 3, "discount": 1.0}
    assert rows[0]["problem"] == synthetic
    assert (out / "best_return.png").stat().st_size > 1000
    assert sorted(p.name for p in (out / "trees").iterdir()) == [
        "pw-uct-seed0.npz",
        "pw-uct-seed1.npz",
        "sequence-seed0.npz",
        "sequence-seed1.npz",
        "voot-seed0.npz",
        "voot-seed1.npz",
    ]


@pytest.mark.slow
def test_first_seed_moves_the_seeds_of_a_planning_run(tmp_path, capsys):
    cfg = tmp_path / "plan.toml"
    cfg.write_text(PLANNING.format(out=tmp_path / "results"))
    code, _, err = gtamp_here(capsys, "run", cfg, "--quiet", "first_seed=100", "budget=10")
    assert code == 0, err
    rows = [json.loads(line) for line in (tmp_path / "results/tiny-plan/runs.jsonl").read_text().splitlines()]
    assert sorted({r["seed"] for r in rows}) == [100, 101]
    code, _, err = gtamp_here(capsys, "run", cfg, "first_seed=-1")
    assert code == 2 and "first_seed: must be an integer >= 0, got -1" in err, err


@pytest.mark.parametrize(
    "edit, message",
    [
        (("{{ c = 0.1 }}", '{{ c = 0.1, proposer = "cma" }}'), "methods[1].options: VOOT: proposer must be"),
        (("dim = 3", "dim = 7"), "problem: Synthetic: no threshold for griewank-7"),
        (
            ('{{ batch = 4 }}\n\n[[methods]]\nlabel = "pw', '{{ bacth = 4 }}\n\n[[methods]]\nlabel = "pw'),
            "methods[0].options:",
        ),
        (
            ('planner = "sequence"\noptions = {{ batch = 4 }}', 'planner = "sequence"\noptions = {{ lam = -1.0 }}'),
            "methods[2].options: sequence search: lam must be",
        ),
    ],
)
def test_a_malformed_planning_config_names_the_key(tmp_path, capsys, edit, message):
    cfg = tmp_path / "bad.toml"
    assert edit[0] in PLANNING, edit
    cfg.write_text(PLANNING.replace(*edit).format(out=tmp_path))
    code, _, err = gtamp_here(capsys, "run", cfg)
    assert code == 2 and message in err, err


ROOMS = """
kind = "planning"
name = "rooms"
budget = 120
seeds = 1
output_dir = "{out}"
save_trees = true

[problem]
domain = "gtamp"
spec = "{spec}"

[[methods]]
label = "voot"
options = {{ batch = 8 }}
"""


@pytest.fixture(scope="module")
def rooms(tmp_path_factory) -> Path:
    """One saved VOOT run of the two-rooms problem (one method, one seed), shared by the tests below:
    its config path; the results lie in `results/rooms` beside it."""
    root = tmp_path_factory.mktemp("rooms")
    spec = Path(__file__).resolve().parent.parent / "configs" / "problems" / "two_rooms.toml"
    cfg = root / "rooms.toml"
    cfg.write_text(ROOMS.format(out=root / "results", spec=spec))
    assert cli.main(["run", str(cfg), "--quiet"]) == 0
    return cfg


@pytest.mark.slow
def test_a_gtamp_planning_config_runs_and_records_the_operators(rooms, tmp_path, capsys):
    row = json.loads((rooms.parent / "results/rooms/runs.jsonl").read_text().splitlines()[0])
    assert row["operators"] == ["pick(b1)", "place(b1, shelf)", "pick(b2)", "place(b2, shelf)"][: row["plan_length"]]
    assert row["plan_length"] >= 1
    assert sorted(row["problem"]) == ["discount", "domain", "engine", "estimate_motion", "settle", "spec"]
    bad = tmp_path / "bad.toml"
    bad.write_text(rooms.read_text().replace('domain = "gtamp"', 'domain = "gtamp"\nengine = "bullet"'))
    code, _, err = gtamp_here(capsys, "run", bad)
    assert code == 2 and "problem.engine: must be 'mujoco' or 'mjx'" in err
    gtamp_keys = "allowed: domain, engine, settle, estimate_motion, spec, discount"
    for key in ("slide = true", "fewest_operations = false", "lookahead = true"):  # other domains' keys
        bad.write_text(rooms.read_text().replace('domain = "gtamp"', f'domain = "gtamp"\n{key}'))
        code, _, err = gtamp_here(capsys, "run", bad)
        name = key.split()[0]
        assert code == 2 and f"problem.{name}: unknown key of the gtamp domain; {gtamp_keys}" in err
    bad.write_text(rooms.read_text().replace('domain = "gtamp"', 'domain = "gtamp"\nengin = "mjx"'))
    code, _, err = gtamp_here(capsys, "run", bad)
    assert code == 2 and "problem.engin: unknown key of the gtamp domain (did you mean 'engine'?)" in err
    bad.write_text(rooms.read_text().replace('domain = "gtamp"', 'domain = "gtam"'))
    code, _, err = gtamp_here(capsys, "run", bad)
    assert code == 2 and "problem.domain: unknown domain 'gtam' (did you mean 'gtamp'?)" in err


@pytest.mark.slow
def test_seeds_in_parallel_match_one_run_per_seed(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY.format(out=tmp_path))
    # VOO without its quadratic model, whose fit rounds differently batched and alone, so that a path can
    # drift (tests/test_maximize.py measures by how much): seeds run in parallel give the per-seed numbers
    no_model = ("methods.0.options.quadratic=0.0", "methods.1.options.quadratic=0.0")
    base = ("run", cfg, "--quiet", "budget=80", "seeds=3", *no_model)
    a = gtamp_here(capsys, *base, f"output_dir={tmp_path / 'a'}")
    b = gtamp_here(capsys, *base, f"output_dir={tmp_path / 'b'}", "seeds_in_parallel=true")
    assert a[0] == 0 and b[0] == 0, a[2] + b[2]

    def load(d):
        return {
            (r["method"], r["seed"]): r["best_y"]
            for r in map(json.loads, (d / "tiny/runs.jsonl").read_text().splitlines())
        }

    ra, rb = load(tmp_path / "a"), load(tmp_path / "b")
    assert len(ra) == 9 and ra.keys() == rb.keys() and all(abs(ra[k] - rb[k]) < 1e-4 for k in ra)


@pytest.mark.slow
def test_render_draws_a_saved_gtamp_plan(rooms):
    results = rooms.parent / "results/rooms"
    proc = gtamp("render", str(results / "runs.jsonl"), cwd=rooms.parent)
    assert proc.returncode == 0, proc.stderr
    png = results / "plan-voot-seed0.png"
    assert png.stat().st_size > 5000 and "top-down:" in proc.stdout
    assert "frame:" in proc.stdout or "no MuJoCo frame: no GL backend here" in proc.stdout
    bad = gtamp("render", str(rooms.parent / "nothing.jsonl"), cwd=rooms.parent)
    assert bad.returncode == 2 and "no such results file" in bad.stderr
