"""BBOB benchmark: VOO against pycma (and the library's CMA-ES wrapper of it) and uniform search on COCO's bbob suite.

    python -m experiments.bench_bbob [--dims 2 5 10 20] [--instances 1 2 3 4 5] [--jobs 2]
    gtamp bench bbob

Every method runs every function × dimension × instance once, for 100·d evaluations, through COCO's own
`bbob` observer: its data land in OUT/exdata/<method>/ for COCO's post-processing (`python -m cocopp
OUT/exdata/*`). Beside it our rows (OUT/runs.jsonl) and the `bbob` section of RESULTS.md: the fraction
of the 51 targets f_opt + 10^k (k = 2, 1.8, …, −8) that the best value reached by 10·d, 30·d and 100·d
evaluations, averaged per method and dimension and per function group, and the precision f − f_opt
reached on the sphere (f1) and the linear slope (f5). Precision is computed in float64 from the values
the problem returned, whatever an optimizer stores. Instances 1–5 evaluate; 6–15 are BBOB's tuning
instances (`--instances 6 … 15 --out benchmarks/bbob/tune --section bbob-tuning`), where VOO's black-box
defaults (`faces`, ω, `quadratic`) were chosen among the `VARIANTS`: `voo` is those defaults;
`voo-rejection` the earlier ones (ω = 0.3, quadratic 0.5, draws past the box rejected); pycma with σ0 = 2,
restarted from COCO's next initial proposal whenever it stops; and `cmaes`, the library's wrapper of
pycma through `maximize` (σ0 = 2, 0.2 of the box, no restarts), timed beside it. `ngopt` (nevergrad's NGOpt,
seeded, budget told) runs only when named: nevergrad 1.0.12, its newest release, fails on every BBOB
problem with numpy 2.4 (its meta-model calls `float()` on a one-element array), so it runs from an
environment of its own with numpy < 2.4, its rows kept beside the others'. The seconds per run include
each method's own overhead per evaluation (batch 1, a host objective), reported beside the table.
"""

from __future__ import annotations

import argparse
import functools
import os
import time
from pathlib import Path

import numpy as np

from experiments import bench, results
from experiments.bench_blackbox import write_section

METHODS = ("voo", "voo-rejection", "pycma", "cmaes", "uniform")
# Settings of VOO run on request, chosen among on the tuning instances (6–15): `faces` at the earlier
# defaults (ω = 0.3, quadratic 0.5), with a smaller ω (fewer uniform draws, more refinement of the best
# cell), with more of the cell draws along the model's step, or both (the new defaults).
VARIANTS = {
    "voo-faces": {"faces": True, "omega": 0.3, "quadratic": 0.5},
    "voo-faces-omega0.1": {"faces": True, "omega": 0.1, "quadratic": 0.5},
    "voo-faces-omega0.2": {"faces": True, "omega": 0.2, "quadratic": 0.5},
    "voo-faces-quadratic0.8": {"faces": True, "omega": 0.3, "quadratic": 0.8},
    "voo-faces-quadratic0.9": {"faces": True, "omega": 0.3, "quadratic": 0.9},
    "voo-faces-omega0.1-quadratic0.8": {"faces": True, "omega": 0.1, "quadratic": 0.8},
}
OPTIONAL = ("ngopt", *VARIANTS)  # run on request: nevergrad needs numpy < 2.4, an environment of its own
DIMS = (2, 5, 10, 20)
BUDGETS = (10, 30, 100)  # evaluations per dimension at which targets are read
EXPONENTS = np.linspace(2.0, -8.0, 51)  # the standard targets f_opt + 10^k
GROUPS = {
    "separable (f1–5)": range(1, 6),
    "moderate (f6–9)": range(6, 10),
    "ill-conditioned (f10–14)": range(10, 15),
    "multimodal (f15–19)": range(15, 20),
    "weak structure (f20–24)": range(20, 25),
}


def reached(best: float) -> float:
    """The fraction of the 51 targets that precision `best` (f − f_opt) reaches."""
    return float(np.mean(best <= 10.0**EXPONENTS))


def _voo(problem, budget: int, seed: int, **options) -> None:
    import gtamp_jax as g

    space = g.Box(problem.lower_bounds, problem.upper_bounds)
    g.maximize(lambda x: -np.array([problem(xi) for xi in x]), space, budget, method="voo", seed=seed, **options)


def _cmaes(problem, budget: int, seed: int) -> None:
    import gtamp_jax as g

    space = g.Box(problem.lower_bounds, problem.upper_bounds)
    g.maximize(lambda x: -np.array([problem(xi) for xi in x]), space, budget, method="cmaes", seed=seed, sigma0=0.2)


def _uniform(problem, budget: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(budget):
        problem(rng.uniform(problem.lower_bounds, problem.upper_bounds))


def _pycma(problem, budget: int, seed: int) -> None:
    import cma

    restart = 0
    while problem.evaluations < budget:
        es = cma.CMAEvolutionStrategy(
            problem.initial_solution_proposal(restart),
            2.0,
            {
                "bounds": [list(problem.lower_bounds), list(problem.upper_bounds)],
                "maxfevals": budget - problem.evaluations,
                "seed": seed + restart,
                "verbose": -9,
            },
        )
        while not es.stop() and problem.evaluations < budget:
            xs = es.ask()
            es.tell(xs, [problem(x) for x in xs])
        restart += 1


def _can_run_ngopt() -> None:
    """Refuse `ngopt` before anything is written where nevergrad is missing or cannot run."""
    try:
        import nevergrad  # noqa: F401
    except ImportError:
        raise SystemExit("bench_bbob: ngopt needs nevergrad: pip install nevergrad==1.0.12") from None
    if tuple(int(v) for v in np.__version__.split(".")[:2]) >= (2, 4):
        raise SystemExit(
            f"bench_bbob: nevergrad 1.0.12 fails with numpy {np.__version__} (its meta-model calls float() on "
            "an array); run ngopt from an environment with numpy < 2.4 (e.g. pip install 'numpy<2.4')"
        )


def _ngopt(problem, budget: int, seed: int) -> None:
    import nevergrad as ng

    param = ng.p.Array(init=problem.initial_solution_proposal()).set_bounds(problem.lower_bounds, problem.upper_bounds)
    param.random_state.seed(seed)
    opt = ng.optimizers.NGOpt(parametrization=param, budget=budget, num_workers=1)
    for _ in range(budget):
        x = opt.ask()
        opt.tell(x, problem(x.value))


RUNNERS = {
    "voo": _voo,
    "voo-rejection": functools.partial(_voo, faces=False, omega=0.3, quadratic=0.5),
    "pycma": _pycma,
    "cmaes": _cmaes,
    "uniform": _uniform,
    "ngopt": _ngopt,
    **{name: functools.partial(_voo, **options) for name, options in VARIANTS.items()},
}


class Bowl:
    """A sphere on BBOB's box, for a warm-up run that compiles a method's functions before any run is timed."""

    def __init__(self, dim: int):
        self.lower_bounds, self.upper_bounds, self.dimension = np.full(dim, -5.0), np.full(dim, 5.0), dim
        self.evaluations = 0

    def __call__(self, x) -> float:
        self.evaluations += 1
        return float(np.sum(np.square(x)))

    def initial_solution_proposal(self, restart: int = 0) -> np.ndarray:
        return np.zeros(self.dimension)


class Recorded:
    """A COCO problem that also keeps every value it returned, so that precision is read in float64."""

    def __init__(self, problem):
        self.problem, self.values = problem, []

    def __call__(self, x) -> float:
        y = float(self.problem(np.asarray(x, np.float64)))
        self.values.append(y)
        return y

    def __getattr__(self, name):
        return getattr(self.problem, name)

    @property
    def evaluations(self) -> int:
        return len(self.values)


def run_method(method: str, dims: list[int], instances: list[int], functions: list[int], out: str) -> list[dict]:
    """Every function × dimension × instance of `method`, observed by COCO under `out`/exdata/`method`."""
    import cocoex

    os.makedirs(out, exist_ok=True)
    os.chdir(out)  # COCO writes under exdata/ of the working directory
    suite = cocoex.Suite(
        "bbob",
        "",
        f"dimensions:{','.join(map(str, dims))} instance_indices:{','.join(map(str, instances))} "
        f"function_indices:{','.join(map(str, functions))}",
    )
    observer = cocoex.Observer("bbob", f"result_folder: {method} algorithm_name: {method}")
    rows, warmup = [], {}
    for problem in suite:
        f, d, i = problem.id_function, problem.dimension, problem.id_instance
        if d not in warmup:  # compiles (VOO's ask and tell for this archive size) out of the timed runs
            t0 = time.perf_counter()
            RUNNERS[method](Bowl(d), max(BUDGETS) * d, seed=0)
            warmup[d] = time.perf_counter() - t0
        f_opt = cocoex.BareProblem("bbob", f, d, i).best_value()
        problem.observe_with(observer)
        recorded, budget = Recorded(problem), max(BUDGETS) * d
        t0 = time.perf_counter()
        RUNNERS[method](recorded, budget, seed=1000 * f + i)
        seconds = time.perf_counter() - t0
        best = np.minimum.accumulate(np.asarray(recorded.values[:budget]) - f_opt)
        rows.append(
            {
                "method": method,
                "function": f,
                "dim": d,
                "instance": i,
                "budget": budget,
                "evaluations": len(recorded.values),
                **{f"precision_{b}d": float(best[min(b * d, len(best)) - 1]) for b in BUDGETS},
                **{f"targets_{b}d": reached(best[min(b * d, len(best)) - 1]) for b in BUDGETS},
                "seconds": seconds,
                "warmup_s": warmup[d],  # this dimension's warm-up run, compiles included
                "ms_per_evaluation": 1e3 * seconds / len(recorded.values),
                **results.provenance(),
            }
        )
        problem.free()
    return rows


def summarise(
    rows: list[dict], methods: list[str], dims: list[int], command: str, data: str | None = "benchmarks/bbob"
) -> str:
    """The `bbob` section: target fractions per method and dimension at each budget, per function
    group at 100·d, the precision on f1 and f5, and milliseconds per evaluation."""
    rows = results.committed(rows, "bbob")
    commits = sorted({r["commit"] for r in rows})
    dates = sorted({r["date"] for r in rows})
    instances = sorted({r["instance"] for r in rows})
    functions = sorted({r["function"] for r in rows})
    named = "f1–f24" if functions == list(range(1, 25)) else ", ".join(f"f{f}" for f in functions)
    out = [
        f"Command: `{command}`. Machine: x86_64, 2 cores. Rows from {', '.join(commits)} on {', '.join(dates)}. "
        f"COCO's bbob suite, functions {named}, instances {', '.join(map(str, instances))}, one run each, "
        "100·d evaluations, batch 1 (host objectives). Each cell: the mean fraction of the 51 targets "
        "f_opt + 10^k, k = 2 … −8, reached by then (higher is better). "
        + (
            f"COCO's own data: `{data}/exdata/`."
            if data
            else "COCO's own data are not kept (the command writes them again)."
        ),
        "",
        "| d | budget | " + " | ".join(methods) + " |",
        "|---|---|" + "---|" * len(methods),
    ]

    def mean(sel, field):
        vals = [r[field] for r in sel]
        return f"{np.mean(vals):.3f}" if vals else "—"

    for d in dims:
        for b in BUDGETS:
            cells = [mean([r for r in rows if r["method"] == m and r["dim"] == d], f"targets_{b}d") for m in methods]
            out.append(f"| {d} | {b}·d | " + " | ".join(cells) + " |")
    out += [
        "",
        "At 100·d with f5 (the linear slope, whose optimum sits in a corner of the box: a proposal that lands "
        "on the box's faces reaches it at once) left out, f1–f4 and f6–f24:",
        "",
        "| d | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for d in dims:
        sel = {m: [r for r in rows if r["method"] == m and r["dim"] == d and r["function"] != 5] for m in methods}
        out.append(f"| {d} | " + " | ".join(mean(sel[m], "targets_100d") for m in methods) + " |")
    out += ["", "By function group at 100·d (all dimensions):", ""]
    out += ["| group | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for name, fs in {**GROUPS, "separable without f5 (f1–4)": range(1, 5)}.items():
        cells = [mean([r for r in rows if r["method"] == m and r["function"] in fs], "targets_100d") for m in methods]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out += ["", "Precision f − f_opt at 100·d (median over instances) on the sphere (f1) and the slope (f5):", ""]
    out += ["| function | d | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for f in (1, 5):
        for d in dims:
            cells = []
            for m in methods:
                vals = [r["precision_100d"] for r in rows if r["method"] == m and r["dim"] == d and r["function"] == f]
                cells.append(f"{np.median(vals):.1e}" if vals else "—")
            out.append(f"| f{f} | {d} | " + " | ".join(cells) + " |")
    out += [
        "",
        "Milliseconds per evaluation, the objective included, after one warm-up run per dimension that "
        "compiles (mean over each dimension's runs; the warm-up's seconds in brackets):",
        "",
    ]
    out += ["| d | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for d in dims:
        cells = []
        for m in methods:
            sel = [r for r in rows if r["method"] == m and r["dim"] == d]
            cells.append(f"{mean(sel, 'ms_per_evaluation')} ({sel[0]['warmup_s']:.2f} s)" if sel else "—")
        out.append(f"| {d} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def _from_rows(out: Path, path: Path, section: str) -> int:
    """The section written again from the rows it summarises, with the command that made them."""
    rows = results.read(out / "runs.jsonl")
    present = {r["method"] for r in rows}
    methods = [m for m in (*METHODS, *OPTIONAL) if m in present]
    dims = sorted({r["dim"] for r in rows})
    instances = sorted({r["instance"] for r in rows})
    command = (
        f"python -m experiments.bench_bbob --dims {' '.join(map(str, dims))} --instances "
        f"{' '.join(map(str, instances))} --methods {' '.join(methods)}` (each method's rows), tables by "
        f"`python -m experiments.bench_bbob --from-rows"
    )
    write_section(path, section, summarise(rows, methods, dims, command))
    print(f"wrote {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS + OPTIONAL)
    parser.add_argument("--dims", nargs="*", type=int, default=list(DIMS))
    parser.add_argument("--instances", nargs="*", type=int, default=[1, 2, 3, 4, 5])
    parser.add_argument("--functions", nargs="*", type=int, default=list(range(1, 25)))
    parser.add_argument("--jobs", type=int, default=2, help="worker processes, one method each")
    parser.add_argument("--out", default="benchmarks/bbob")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    parser.add_argument(
        "--section", default="bbob", help="the RESULTS section to write (bbob-tuning for instances 6–15)"
    )
    parser.add_argument(
        "--from-rows", action="store_true", help="only write the section again from the committed rows (no run)"
    )
    args = parser.parse_args(argv)
    if args.from_rows:
        return _from_rows(Path(args.out), Path(args.results), args.section)
    for name, values, allowed in (
        ("--dims", args.dims, DIMS),
        ("--instances", args.instances, range(1, 16)),
        ("--functions", args.functions, range(1, 25)),
    ):
        bad = [v for v in values if v not in allowed]
        if bad or not values:
            raise SystemExit(f"bench_bbob: {name} {bad or '(none)'}: choose from {list(allowed)}")
    if "ngopt" in args.methods:
        _can_run_ngopt()
    out = Path(args.out).resolve()
    for m in args.methods:  # COCO numbers a folder that exists instead of replacing it
        folder = out / "exdata" / m
        if folder.exists():
            for p in sorted(folder.rglob("*"), reverse=True):
                p.unlink() if p.is_file() else p.rmdir()
            folder.rmdir()
    kept = (
        [r for r in results.read(out / "runs.jsonl") if r["method"] not in args.methods]
        if (out / "runs.jsonl").exists()
        else []
    )  # a method run again replaces all its rows, as its COCO folder
    writer = results.Writer(out / "runs.jsonl")
    for row in kept:
        writer.append(row)
    with bench.pool(min(args.jobs, len(args.methods))) as ex:
        futures = {
            m: ex.submit(run_method, m, args.dims, args.instances, args.functions, str(out)) for m in args.methods
        }
        for m, future in futures.items():
            for row in future.result():
                writer.append(row)
            print(f"{m}: {len(futures[m].result())} runs", flush=True)
    command = "python -m experiments.bench_bbob " + " ".join(
        [f"--dims {' '.join(map(str, args.dims))}", f"--instances {' '.join(map(str, args.instances))}"]
        + ([f"--functions {' '.join(map(str, args.functions))}"] if len(args.functions) < 24 else [])
        + ([f"--methods {' '.join(args.methods)}"] if tuple(args.methods) != METHODS else [])
        + ([f"--out {args.out} --section {args.section}"] if args.section != "bbob" else [])
    )
    shown = [m for m in METHODS + OPTIONAL if any(r["method"] == m for r in writer.rows)]  # the kept methods' too
    dims = sorted({r["dim"] for r in writer.rows})
    write_section(Path(args.results), args.section, summarise(writer.rows, shown, dims, command, args.out))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
