"""Planning benchmark: VOOT against PW-UCT, DOOT and RandDOOT on the synthetic domains (horizon 20).

    python -m experiments.bench_planning [--seeds 10] [--budget 10000] [--jobs 2] [--resume]
        [--domains griewank-10 ...] [--methods voot doot ... "voot K=8" "voot K=32"]
        [--first-seed 100 --section planning-tuning --methods "voot ω=0.3" "voot ω=0.1" ...]

Every method × domain × seed is one run in its own worker process (`--jobs` of them); each finished
run is appended to `OUT/runs.jsonl` at once with its commit, date and options, so `--resume` after an
interruption re-runs only what is missing. Writes one PNG of best return vs simulations per domain
and the `planning` section of `benchmarks/RESULTS.md`: final returns, the return at 2000 simulations
beside the budget's, the share of simulations that evaluated a new κ, the original implementation's
Griewank-10 returns beside ours at its checkpoints, and batched VOOT (K = 8, 32, three times the budget)
read at the K = 1 run's seconds and at its simulations.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import jax
import numpy as np

from experiments import bench, results
from experiments.bench_blackbox import write_section
from experiments.planning import cost, curve
from gtamp_jax import voot

DOMAINS = [(name, dim) for name in ("griewank", "rastrigin", "shekel") for dim in (3, 10, 20)]
REFERENCE = voot.PRESETS["voot-reference"].options()  # the reference VOOT's driver, uncapped
METHODS = {
    "voot": {},
    "voot (reference)": REFERENCE,
    "voot capped": {**REFERENCE, "max_width": 64},
    "doot": {"proposer": "doo"},
}
METHODS |= {
    f"pw-uct δ={d} c={c}": {**voot.PRESETS["pw-uct"].options(), "delta": d, "c": c}
    for d in (0.3, 0.8)
    for c in (0.1, 1.0)
}
# VOOT's ω, run on request only (`--methods`): the values its default was chosen among, on tuning seeds
# (`--first-seed 100`), each named with its ω so that the rows keep their meaning when the default moves
VARIANTS = {f"voot ω={w}": {"omega": w} for w in (0.3, 0.2, 0.1, 0.05)}
BATCHED = (8, 32)  # `voot` with K lanes, run for three times the budget and read at the K = 1 run's seconds too
CHECKPOINTS = (500, 1000, 2000, 5000, 10000)
# The original code with its own settings on Griewank-10 (best return at each checkpoint), from
# benchmarks/original/planning.json.
ORIGINAL = {
    k: tuple(v)
    for k, v in json.loads(
        (Path(__file__).resolve().parents[1] / "benchmarks" / "original" / "planning.json").read_text()
    )["griewank-10"].items()
}


def one_run(name: str, dim: int, label: str, options: dict, seed: int, budget: int, batch: int = 1) -> dict:
    from envs.synthetic import Synthetic
    from gtamp_jax import voot

    res = voot.search(Synthetic(name, dim), budget, seed=seed, batch=batch, **options)
    at, hist = curve(res.history)
    return {
        "objective": name,
        "dim": dim,
        "method": label,
        "options": options,
        "seed": seed,
        "budget": budget,
        "batch": batch,
        "best_return": res.best_return,
        "status": res.status,
        "plan_length": len(res.best_plan),
        "at_checkpoints": [float(res.history[c - 1]) for c in CHECKPOINTS if c <= len(res.history)],
        "curve_at": at,
        "history": hist,
        "seconds": res.seconds[np.asarray(at) - 1].tolist(),
        **cost(res),
        **results.provenance(),
    }


def key(row: dict) -> tuple:
    return (
        row["objective"],
        row["dim"],
        row["method"],
        json.dumps(row.get("options", {}), sort_keys=True),
        row["seed"],
        row["budget"],
        row.get("batch", 1),
    )


def summarise(rows: list[dict], seeds: int, budget: int, command: str) -> str:
    base = [r for r in rows if r["batch"] == 1]
    by: dict = {}
    for r in base:
        by.setdefault((r["objective"], r["dim"], r["method"]), []).append(r)
    methods = [m for m in (*METHODS, *VARIANTS) if any(r["method"] == m for r in base)]
    domains = [d for d in DOMAINS if any((r["objective"], r["dim"]) == d for r in base)]
    out = [
        f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}. Rows "
        f"from commits {', '.join(sorted({r.get('commit', '?') for r in rows}))} on "
        f"{', '.join(sorted({r.get('date', '?') for r in rows}))}. "
        f"Synthetic domains, horizon 20, reference scoring (feasible: value + 100, Shekel + 1; infeasible: "
        f"value − 2, and the episode stops). {budget} simulations, batch 1; mean ± 95% CI of the best return over "
        "the seeds in brackets (higher is better; 20 feasible steps at the optimum give 2000, Shekel 20 + 20·max).",
        "",
        f"`voot` is the library's default (VOO proposer, ω = {voot.Proposal.omega}, one new κ per simulation, "
        "progressive widening "
        "|A| ≤ N^0.5 with no cap, a fresh node continued with the best plan's κ (`graft`), a walk that would try "
        "nothing new widening its last node, a batch's further lanes there the nodes of their paths furthest behind "
        "their allowance (`widen_last`, `widen_at`), a "
        "node with no feasible κ whose best reward stopped rising for 200 κ starting its VOO over (`restart`), "
        "greedy c = 0, max backup); `voot (reference)` the reference's driver uncapped (re-evaluation widening "
        "w = 5, decay 0.9, no graft, no restarts); `voot capped` the same "
        "with at most 64 κ a node (the earlier default). `doot`: the DOO proposer (λ = 0.5, cell centres) with "
        "`voot`'s driver. PW-UCT: uniform proposals, widening |A| ≤ δ·N(s) uncapped, UCB weight c, no graft.",
        "",
    ]
    out += bench.table(
        base, domains, methods, lambda runs: results.cell([r["best_return"] for r in runs]) + f" ({len(runs)})"
    )
    tuned = [m for m in methods if m in VARIANTS]
    if len(tuned) > 1:  # the rule the default ω was chosen by: the best mean rank over the domains
        rank = {m: [] for m in tuned}
        for d in domains:
            means = {m: np.mean([r["best_return"] for r in by.get((*d, m), [])]) for m in tuned}
            for i, m in enumerate(sorted(tuned, key=lambda m: -means[m])):
                rank[m].append(i + 1)
        out += [
            "",
            "Mean rank of the mean best return over the domains (1: best): "
            + ", ".join(f"{m} {np.mean(rank[m]):.2f}" for m in tuned)
            + ".",
        ]
    out += [
        "",
        "Best return at 2000 simulations → at the budget, and the share of simulations that evaluated a new κ "
        "(over the whole budget; lowest tenth):",
        "",
    ]
    out += bench.table(
        base,
        domains,
        methods,
        lambda runs: (
            f"{results.fmt(np.mean([r['at_checkpoints'][min(2, len(r['at_checkpoints']) - 1)] for r in runs]))} → "
            f"{results.fmt(np.mean([r['best_return'] for r in runs]))}; "
            f"{np.mean([r['fresh_share'] for r in runs]):.0%} ({min(min(r['fresh_share_tenths']) for r in runs):.0%})"
        ),
    )
    out += ["", "Wall seconds per run after compile, and evaluations per second:", ""]
    out += bench.table(
        base,
        domains,
        methods,
        lambda runs: (
            f"{np.mean([r['wall_s'] for r in runs]):.2f} s, {np.mean([r['evaluations_per_s'] for r in runs]):.0f}/s"
        ),
    )
    marks = [c for c in CHECKPOINTS if c <= budget]
    out += [
        "",
        "Griewank-10 against the original code run with its own settings (`benchmarks/original/planning.json`; "
        "best return at each number of simulations):",
        "",
        "| method | " + " | ".join(str(c) for c in marks) + " |",
        "|---|" + "---|" * len(marks),
    ]
    for label, values in ORIGINAL.items():
        out.append(f"| original {label} | " + " | ".join(str(v) for v in values[: len(marks)]) + " |")
    for m in methods:
        mine = by.get(("griewank", 10, m))
        if mine:
            cols = [results.cell([r["at_checkpoints"][i] for r in mine]) for i in range(len(marks))]
            out.append(f"| {m} | " + " | ".join(cols) + " |")
    batched = [r for r in rows if r["batch"] > 1]
    if batched:
        out += [
            "",
            f"`voot` with K lanes a iteration, run for {3 * budget} simulations and read at the K = 1 run's search "
            "seconds (equal wall time) and at its simulations (equal simulations); evaluations per second beside "
            "K = 1's:",
            "",
            "| domain | K | seeds | K = 1 | equal wall time | equal simulations | evaluations/s (K = 1) |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, dim in domains:
            ones = {r["seed"]: r for r in by.get((name, dim, "voot"), [])}
            for k in BATCHED:
                mine = [
                    r for r in batched if (r["objective"], r["dim"], r["batch"]) == (name, dim, k) and r["seed"] in ones
                ]
                if not mine:
                    continue
                wall = [bench.at_seconds(r, ones[r["seed"]]["wall_s"]) for r in mine]
                sims = [r["at_checkpoints"][len(marks) - 1] for r in mine]
                alone = results.cell([ones[r["seed"]]["best_return"] for r in mine])
                out.append(
                    f"| {name}-{dim} | {k} | {len(mine)} | {alone} | {results.cell(wall)} | {results.cell(sims)} "
                    f"| {np.mean([r['evaluations_per_s'] for r in mine]):.0f} "
                    f"({np.mean([ones[r['seed']]['evaluations_per_s'] for r in mine]):.0f}) |"
                )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    args = bench.arguments(
        __doc__,
        "benchmarks/planning",
        DOMAINS,
        argv,
        lambda p: (
            p.add_argument("--methods", nargs="*", default=[*METHODS, *(f"voot K={k}" for k in BATCHED)]),
            p.add_argument("--first-seed", type=int, default=0, help="tuning runs use seeds from 100"),
            p.add_argument("--section", default="planning", help="the RESULTS.md section written"),
        ),
    )
    known = [*METHODS, *VARIANTS, *(f"voot K={k}" for k in BATCHED)]
    if unknown := [m for m in args.methods if m not in known]:
        raise SystemExit(f"--methods: unknown {', '.join(unknown)}; choose among {', '.join(known)}")
    out = Path(args.out)
    writer, done = bench.resumable(out / "runs.jsonl", key, args.resume)
    jobs = []
    for name, dim in args.wanted:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            jobs += [
                (name, dim, label, options, seed, args.budget)
                for label, options in (METHODS | VARIANTS).items()
                if label in args.methods
            ]
            jobs += [
                (name, dim, "voot", {}, seed, 3 * args.budget, k) for k in BATCHED if f"voot K={k}" in args.methods
            ]
    jobs = [
        j
        for j in jobs
        if key(
            {
                "objective": j[0],
                "dim": j[1],
                "method": j[2],
                "options": j[3],
                "seed": j[4],
                "budget": j[5],
                "batch": j[6] if len(j) > 6 else 1,
            }
        )
        not in done
    ]
    bench.run_all(
        one_run,
        jobs,
        args.jobs,
        writer,
        lambda r: (
            f"{r['objective']}-{r['dim']} {r['method']} K={r['batch']} "
            f"seed {r['seed']}: {r['best_return']:.1f} in {r['wall_s']:.1f} s"
        ),
    )
    rows = bench.sort_and_plot(
        [r for r in writer.rows if r["batch"] == 1], DOMAINS, [*METHODS, *VARIANTS], out, "simulations"
    )
    rows += [r for r in writer.rows if r["batch"] > 1]
    command = f"python -m experiments.bench_planning --seeds {args.seeds} --budget {args.budget} --jobs {args.jobs}"
    if [f"{n}-{d}" for n, d in args.wanted] != [f"{n}-{d}" for n, d in DOMAINS]:
        command += " --domains " + " ".join(f"{n}-{d}" for n, d in args.wanted)
    if args.first_seed:
        command += f" --first-seed {args.first_seed}"
    if args.section != "planning":
        command += f" --section {args.section} --out {args.out} --methods " + " ".join(f'"{m}"' for m in args.methods)
    write_section(Path(args.results), args.section, summarise(rows, args.seeds, args.budget, command))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
