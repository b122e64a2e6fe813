"""Specs solved by subproblems: the chain that chooses for the fewest operations against the plain one
(`fewest_operations = false`: shortest motions, the best-return goal plan) on the same seeds, each plan's
operations beside the spec's lower bound (`envs.bound`); VOOT against uniform proposals and sequence
search on the same decomposition; look-ahead placement against greedy placement.

    python -m experiments.bench_specs [--seeds 10] [--jobs 2] [--configs C ...] [--methods voot]
        [--chains fewest plain] [--resume]

Runs the planning configs `configs/planning/spec_*.toml` (their budgets: simulations per subproblem),
every config × chain × method × seed in its own worker process, appending each finished row to
`OUT/runs.jsonl` (`--resume` re-runs only what is missing). Writes one PNG per config (task objects
packed vs simulations) and the `specs` section of `benchmarks/RESULTS.md`: success over seeds, operations
in the plan, the lower bound and the share of solved runs within 2 of it, how often the fewest-operations
chain used more operations than the plain one on the same seed, return, wall and compile seconds per run,
and the subproblem that failed most often.
"""

from __future__ import annotations

import argparse
import collections
import os
import platform
import tomllib
from pathlib import Path

import jax
import numpy as np

from experiments import bench, planning, plots, results
from experiments.bench_blackbox import write_section

CONFIGS = [
    "spec_two_regions_blocked",
    "spec_three_regions",
    "spec_lookahead",
    "spec_lookahead_greedy",
    "spec_doorway",
    "spec_warehouse_orders",
    "spec_warehouse_vault",
    "spec_warehouse_shared",
]
CHAINS = ("fewest", "plain")


def methods(name: str) -> list[str]:
    """The method labels of the planning config `name`."""
    raw = tomllib.loads(Path(f"configs/planning/{name}.toml").read_text())
    return [m["label"] for m in raw["methods"]]


def one_run(name: str, chain: str, label: str, seed: int) -> dict:
    from experiments import planning
    from experiments.config import from_dict

    raw = tomllib.loads(Path(f"configs/planning/{name}.toml").read_text())
    raw["problem"]["fewest_operations"] = chain == "fewest"
    cfg = from_dict(planning.PlanningConfig, raw)
    method = next(m for m in cfg.methods if m.label == label)
    row = planning.one_run(cfg, method, seed, raw)
    return row | {"config_name": name, "chain": chain}


def summarise(rows: list[dict], command: str) -> str:
    rows = results.committed(rows, "specs")
    out = [
        f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}. "
        f"Rows from commits {', '.join(sorted({r['commit'] for r in rows if 'commit' in r}))} on "
        f"{', '.join(sorted({r['date'] for r in rows if 'date' in r}))}. "
        "Each subproblem is searched by VOOT's driver (batch 8) with VOO proposals (`voot`) or uniform ones "
        "(`uniform`), or by sequence search with its defaults (`sequence`, batch 8; its budget counts "
        "evaluations); `spec_lookahead_greedy` is `spec_lookahead` with placements that do not look ahead. "
        "Chain `fewest`: the choices for the fewest operations (detours, parking out of later motions' way, "
        "blockers packed first); `plain`: shortest motions and the best-return goal plan, on the same seeds. "
        "Up to 2 fresh searches of a subproblem that ends without its goal, then up to twice per region a return "
        "to the object packed before, one object further back at a failure before the chain got past the last "
        "(`backtracks`: how many over the runs; a run solved without one is the same at every commit since the "
        "option came, so earlier solved rows count 0). Operations and return over the "
        'solved runs (mean ± 95% CI); "above plain": solved seeds where the fewest-operations chain used '
        "more operations than the plain chain on the same seed and method; search seconds exclude compiles, "
        "total seconds are end to end (the bound's own seconds excluded).",
        "",
        "| config | chain | method | sims / search | solved | operations | lower bound | within bound + 2 "
        "| above plain | return | backtracks | search s / run | compile s / run | total s / run "
        "| most frequent failure |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    ops_of = {
        (r["config_name"], r["chain"], r["method"], r["seed"]): r["num_operations"]
        for r in rows
        if r["status"] == "solved"
    }
    for name in CONFIGS:
        for chain in CHAINS:
            for method in dict.fromkeys(r["method"] for r in rows if r["config_name"] == name):
                mine = [r for r in rows if (r["config_name"], r["chain"], r["method"]) == (name, chain, method)]
                if not mine:
                    continue
                solved = [r for r in mine if r["status"] == "solved"]
                fails = collections.Counter(r["failure"].split(":")[0] for r in mine if r["status"] != "solved")
                ops = f"{np.mean([r['num_operations'] for r in solved]):.1f}" if solved else "–"
                bound, near = planning.bound_cells(solved)
                pairs = [
                    (r["num_operations"], ops_of[(name, "plain", method, r["seed"])])
                    for r in solved
                    if (name, "plain", method, r["seed"]) in ops_of
                ]
                above = f"{sum(a > b for a, b in pairs)}/{len(pairs)}" if chain == "fewest" and pairs else "–"
                ret = results.cell([r["best_return"] for r in solved]) if solved else "–"
                worst = f"{fails.most_common(1)[0][0]} ({fails.most_common(1)[0][1]})" if fails else "–"
                out.append(
                    f"| {name} | {chain} | {method} | {mine[0]['budget']} | {len(solved)}/{len(mine)} | {ops} "
                    f"| {bound} | {near} | {above} | {ret} | {sum(r.get('backtracks', 0) for r in mine)} "
                    f"| {np.mean([r['wall_s'] for r in mine]):.1f} "
                    f"| {np.mean([r['compile_s'] for r in mine]):.1f} | {np.mean([r['total_s'] for r in mine]):.1f} "
                    f"| {worst} |"
                )
    return "\n".join(out)


def bounds_table(rows: list[dict], command: str) -> str:
    """Per shipped spec: the chain's bound (`envs.bound.lower_bound`, as the rows recorded it), the bound that
    holds for every plan (`geometric_bound`, from the spec file) and the fewest operations a solved run
    reached, with the gap between the bounds."""
    from envs import bound, spec

    rows = results.committed(rows, "spec bounds")
    out = [
        f"Command: `{command}` (from the committed rows of the `specs` section; no search is run), the geometric "
        f"bound computed at {results.provenance()['commit']} on {results.provenance()['date']}. Rows from commits "
        f"{', '.join(sorted({r['commit'] for r in rows if 'commit' in r}))}. The chain's bound holds for "
        "the plans the decomposition builds (its approach angles, detours and placement grid): every solved run "
        "landing on it says the chain reaches its own optimum, not that no plan does better. The geometric "
        "bound holds for every plan: 2 per task object outside its region, 2 per obstacle that leaves the "
        "robot's start cut off, with only the walls beside it, from every base position that could pick a "
        "task object or set it down in its region (relaxed towards reachable: the base's inscribed disk, the "
        "arm and the object as a thin chain around the walls).",
        "",
        "| spec | task objects | chain's bound | geometric bound (obstacles it must move) | gap "
        "| fewest operations solved | solved runs at the chain's bound |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in CONFIGS:
        mine = [r for r in rows if r["config_name"] == name and r["chain"] == "fewest" and r["status"] == "solved"]
        raw = tomllib.loads(Path(f"configs/planning/{name}.toml").read_text())
        if not mine or raw["problem"].get("lookahead") is False:  # the greedy twin: the same spec
            continue
        geometric = bound.geometric_bound(spec.load(raw["problem"]["spec"]))
        chain = sorted({r["operations_bound"] for r in mine if r.get("operations_bound") is not None})
        least = min(r["num_operations"] for r in mine)
        at = sum(r.get("operations_gap") == 0 for r in mine)
        moved = ", ".join(geometric.necessary) or "none"
        gap = "/".join(str(c - geometric.operations) for c in chain) or "–"
        out.append(
            f"| {Path(raw['problem']['spec']).stem} | {geometric.task_objects} | {'/'.join(map(str, chain)) or '–'} "
            f"| {geometric.operations} ({moved}) | {gap} | {least} | {at}/{len(mine)} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/specs")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    parser.add_argument("--configs", nargs="+", choices=CONFIGS, default=CONFIGS, help="planning configs to run")
    parser.add_argument("--methods", nargs="+", help="method labels to run (default: every config's)")
    parser.add_argument("--chains", nargs="+", choices=CHAINS, default=list(CHAINS))
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--bounds", action="store_true", help="only write the bounds section from the committed rows")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.bounds:
        rows = results.read(out / "runs.jsonl")
        write_section(
            Path(args.results), "spec bounds", bounds_table(rows, "python -m experiments.bench_specs --bounds")
        )
        print(f"wrote {args.results}")
        return 0
    writer, done = bench.resumable(
        out / "runs.jsonl", lambda r: (r["config_name"], r["chain"], r["method"], r["seed"]), args.resume
    )
    jobs = [
        (c, chain, m, s)
        for c in args.configs
        for chain in args.chains
        for m in methods(c)
        if args.methods is None or m in args.methods
        for s in range(args.seeds)
        if (c, chain, m, s) not in done
    ]
    bench.run_all(
        one_run,
        jobs,
        args.jobs,
        writer,
        lambda row: (
            f"{row['config_name']} {row['chain']} {row['method']} seed {row['seed']}: "
            f"{row['status']} {row['num_operations']} ops (bound {row['operations_bound']}) in {row['total_s']:.1f} s"
        ),
    )
    rows = sorted(writer.rows, key=lambda r: (CONFIGS.index(r["config_name"]), r["chain"], r["method"], r["seed"]))
    for name in CONFIGS:
        mine = [r | {"method": f"{r['method']} ({r['chain']})"} for r in rows if r["config_name"] == name]
        if mine:
            plots.best_so_far(
                mine,
                out / f"{name}.png",
                title=name,
                xlabel="simulations over all subproblems",
                ylabel="task objects packed",
            )
    command = f"python -m experiments.bench_specs --seeds {args.seeds} --jobs {args.jobs}" + (
        f" --methods {' '.join(args.methods)}" if args.methods else ""
    )
    write_section(Path(args.results), "specs", summarise(rows, command))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
