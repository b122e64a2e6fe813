"""Sequence-search benchmark: best-first search over κ prefixes (with and without the radius term)
against VOOT and PW-UCT on the synthetic domains, best return vs evaluations, plus skeleton pruning.

    python -m experiments.bench_sequence [--seeds 10] [--budget 10000] [--jobs 2] [--resume] [--domains ...]

Sequence search spends `budget` evaluations; VOOT and PW-UCT run `budget` simulations (fewer
evaluations: a simulation that selects a dead end evaluates nothing) and are plotted against the
evaluations they spent. Each finished run is appended to `OUT/runs.jsonl` at once (`--resume` re-runs
only what is missing; rows of a method's earlier options stay on file, out of the tables). Writes one
PNG per domain and the `sequence` section of benchmarks/RESULTS.md.
"""

from __future__ import annotations

import json
import os
import platform
from concurrent.futures import as_completed
from pathlib import Path

import jax
import numpy as np

from experiments import bench, results
from experiments.bench_blackbox import write_section
from gtamp_jax import voot

DOMAINS = [(name, dim) for name in ("griewank", "rastrigin", "shekel") for dim in (10, 20)]
METHODS = {
    "sequence": ("sequence", {"refine": "best", "first_level": 1, "restart": 200}),
    "sequence (learned ĥ)": ("sequence", {"learn_heuristic": True, "refine": "best", "first_level": 1, "restart": 200}),
    "best-first": ("sequence", {"use_radius": False, "refine": "own", "first_level": 0}),
    "voot": ("voot", {}),
    "pw-uct δ=0.5 c=0.1": (
        "voot",
        voot.PRESETS["pw-uct"].options(),
    ),
}


def one_run(name: str, dim: int, label: str, seed: int, budget: int) -> dict:
    from envs.synthetic import Synthetic
    from gtamp_jax import sequence_search

    planner, options = METHODS[label]
    search = sequence_search.search if planner == "sequence" else voot.search
    res = search(Synthetic(name, dim), budget, seed=seed, **options)
    spent = np.asarray(res.evaluations)
    marks = np.unique(np.linspace(1, budget, 100).astype(int))
    # best return once `m` evaluations were spent: the last simulation whose evaluations are ≤ m
    upto = np.searchsorted(spent, marks, side="right") - 1
    curve = np.where(upto >= 0, res.history[np.maximum(upto, 0)], -np.inf)
    return {
        "objective": name,
        "dim": dim,
        "method": label,
        "options": options,
        "seed": seed,
        "budget": budget,
        "best_return": res.best_return,
        "num_evaluations": int(spent[-1]),
        "status": res.status,
        "curve_at": marks.tolist(),
        "history": curve.tolist(),
        "wall_s": res.wall_s,
        "compile_s": res.compile_s,
        **results.provenance(),
    }


def key(row: dict) -> tuple:
    """Everything that changes a run: a row of other options or another budget is not this one."""
    options = json.dumps(row.get("options", {}), sort_keys=True)
    return row["objective"], row["dim"], row["method"], options, row["seed"], row["budget"]


def pruning_demo() -> dict:
    """Two skeletons of one Griewank-3 domain, the second strictly worse (every reward 150 lower, ĥ
    admissible for each): the worse one is pruned and the budget moves to the other."""
    from envs.synthetic import Synthetic
    from gtamp_jax import sequence_search
    from gtamp_jax.problem import Transition

    class Worse(Synthetic):
        def step(self, state, depth, kappa):
            out = super().step(state, depth, kappa)
            return Transition(out.state, out.reward - 150.0, out.feasible, out.goal)

        def heuristic(self, states, depth):
            return super().heuristic(states, depth) - 150.0 * (self.horizon - np.asarray(depth, np.float64))

    good, worse = Synthetic("griewank", 3, horizon=5), Worse("griewank", 3, horizon=5)
    res = sequence_search.search([worse, good], 2000, seed=0)
    return {
        "pruned": res.pruned,
        "evaluations_per_skeleton": res.evaluations_per_skeleton,
        "best_return": res.best_return,
        "skeleton": res.skeleton,
    }


def summarise(rows: list[dict], demo: dict, seeds: int, budget: int, command: str) -> str:
    methods = list(METHODS)
    out = [
        f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}. "
        f"Rows from commits {', '.join(sorted({r.get('commit', '?') for r in rows}))} on "
        f"{', '.join(sorted({r.get('date', '?') for r in rows}))}. "
        f"Synthetic domains of the planning benchmark (horizon 20, reference scoring); seeds per domain: "
        + ", ".join(
            f"{n}-{d} {len({r['seed'] for r in rows if (r['objective'], r['dim']) == (n, d)})}" for n, d in DOMAINS
        )
        + ". "
        f"Sequence search: {budget} evaluations, batch 8, λ = 0.2 of the observed reward range per unit-cube "
        "distance, ω = 0.1, dead ends after 8 infeasible continuations and 16× the mean tries to a node's first "
        "feasible κ, and a cut that refines a node draws in the cell of the node's κ with the best return "
        "through it, from VOO's first shrink level, and a node whose climb of infeasible values has not risen in "
        "200 κ draws anew from uniform (`refine` best, `first_level` 1, `restart` 200); `sequence`: the "
        "domain's admissible ĥ = (bonus + maximum) per depth left; `sequence (learned ĥ)`: the domain's ĥ "
        "ignored and one learned from the search (as for a problem with none); `best-first`: no radius term, "
        "each cut in the chosen prefix's own cell, drawn uniformly over it (`refine` own, `first_level` 0, "
        "the defaults). VOOT (the "
        f"library's defaults) / PW-UCT: {budget} simulations, evaluations spent in brackets. Mean ± 95% CI of "
        "the best return.",
        "",
    ]

    def best(runs):
        return (
            results.cell([r["best_return"] for r in runs]) + f" ({np.mean([r['num_evaluations'] for r in runs]):.0f})"
        )

    out += bench.table(rows, DOMAINS, methods, best)
    out += ["", f"At equal evaluations — the best return once {budget} evaluations were spent:", ""]
    out += bench.table(rows, DOMAINS, methods, lambda runs: results.cell([r["history"][-1] for r in runs]))
    out += ["", "Wall seconds per run after compile:", ""]
    out += bench.table(rows, DOMAINS, methods, lambda runs: f"{np.mean([r['wall_s'] for r in runs]):.1f}")
    (pruned,) = demo["pruned"] or [None]
    out += [
        "",
        "Skeleton switching: two skeletons of Griewank-3, horizon 5, the second with every reward 150 "
        "lower (and its ĥ lowered to match), 2000 evaluations in one queue: "
        + (
            f"skeleton {pruned['skeleton']} pruned after {pruned['evaluations']} evaluations (best bound "
            f"{pruned['best_bound']:.1f} < best complete return {pruned['incumbent']:.1f}); "
            if pruned
            else "nothing pruned; "
        )
        + f"evaluations per skeleton {demo['evaluations_per_skeleton']}, best return {demo['best_return']:.1f} "
        f"from skeleton {demo['skeleton']}.",
    ]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    args = bench.arguments(__doc__, "benchmarks/sequence", DOMAINS, argv)
    out = Path(args.out)
    writer, done = bench.resumable(out / "runs.jsonl", key, args.resume)
    options = {m: json.dumps(o, sort_keys=True) for m, (_, o) in METHODS.items()}
    jobs = [  # seed by seed, so that a run cut short leaves every domain and method with the same seeds
        (n, d, m, s)
        for s in range(args.seeds)
        for n, d in args.wanted
        for m in METHODS
        if (n, d, m, options[m], s, args.budget) not in done
    ]
    with bench.pool(args.jobs) as workers:
        demo_future = workers.submit(pruning_demo)
        for future in as_completed([workers.submit(one_run, *job, args.budget) for job in jobs]):
            row = future.result()
            writer.append(row)
            print(
                f"{row['objective']}-{row['dim']} {row['method']} seed {row['seed']}: {row['best_return']:.1f} "
                f"({row['num_evaluations']} evaluations) in {row['wall_s']:.1f} s",
                flush=True,
            )
        demo = demo_future.result()
    current = [r for r in writer.rows if json.dumps(r.get("options", {}), sort_keys=True) == options.get(r["method"])]
    rows = bench.sort_and_plot(current, DOMAINS, list(METHODS), out, "evaluations")  # earlier options stay on file
    command = f"python -m experiments.bench_sequence --seeds {args.seeds} --budget {args.budget} --jobs {args.jobs}"
    write_section(Path(args.results), "sequence", summarise(rows, demo, args.seeds, args.budget, command))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
