"""Where a G-TAMP κ's milliseconds go, and the evaluations per second of batches K = 1, 8, 32.

    python -m experiments.bench_kappa [--domains packing fetching] [--batches 1 8 32] [--simulations 300]
        [--tree PATH] [--end-to-end packing spec_doorway ...] [--seeds 3] [--out benchmarks/kappa/runs.jsonl]

The library's VOOT with the reference's screening and root switching (`voot (ours) + n_back`: 50
screened candidates per κ, root switch after 10 feasible κ, a stalled switch undone after 50
simulations) on the reference packing instance 0 and the fetching house, after a 20-simulation warm-up
of another seed in the same process (so that compiles and each carried box's first sweep of the walls
fall mostly outside the timed search; both are counted where they still happen). Each (domain, K) runs
in a fresh process. Seconds are exclusive (a timed function's time less the timed functions it calls),
by what the code does: proposals (the VOO kernel), the host side of screening and stepping (operator
geometry, end configurations), the roadmap's lazy search (routes, bookkeeping), shortest paths
(Dijkstra), the exact box test, the engine, JAX dispatch around the evaluator, compiles, and the rest
(the tree, the driver). `--tree PATH` runs the code of another checkout (a worktree of an earlier
commit) with this script, which times whatever of these functions that code has; its rows name its
commit. `--end-to-end`: instead, whole runs in a fresh process each, from building the problem to the
answer (compiles included, the persistent cache off): `packing`, one 3000-simulation search of the
library's VOOT as above on instance `seed`; a `spec_*` config, its `voot` method's chained plan. Rows
append to OUT; the `kappa` section of `benchmarks/RESULTS.md` shows each commit's rows.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from experiments.bench_blackbox import write_section

OURS = {"attempts": 50, "n_switch": 10, "n_back": 50}
SECTIONS = {  # section: (module, object, attribute) of each function timed into it, where the code has it
    "proposals": [
        ("gtamp_jax.proposers", "VOOProposer", "propose"),
        ("gtamp_jax.proposers", "UniformProposer", "propose"),
    ],
    "screening and stepping": [
        ("envs.gtamp", "GTAMP", "screen_batch"),
        ("envs.gtamp", "GTAMP", "step_batch"),
        ("envs.gtamp", "GTAMP", "explain"),
        ("envs.gtamp", "GTAMP", "_decide_all"),
    ],
    "motion search": [("envs.motion", "Roadmap", "plan")],
    "shortest paths": [("envs.motion", None, "dijkstra")],
    "exact box test": [
        ("envs.broadphase", None, "separated"),
        ("envs.broadphase", None, "decide"),
        ("envs.broadphase", None, "decide_alone"),
        ("envs.broadphase", None, "swept_apart"),
        ("envs.motion", None, "separated"),
        ("envs.motion", None, "decide"),
        ("envs.motion", None, "decide_alone"),
        ("envs.motion", None, "swept_apart"),
    ],
    "engine": [("envs.checks", "NativeChecker", "__call__"), ("envs.checks", "NativeChecker", "settle")],
    "evaluator and dispatch": [("gtamp_jax.voot", "_Search", "_evaluate"), ("gtamp_jax.voot", "_Search", "_screened")],
}


def _timers() -> dict[str, float]:
    """Wrap every function of `SECTIONS` the loaded code has with an exclusive timer; returns the totals."""
    import importlib

    totals = dict.fromkeys(SECTIONS, 0.0)
    stack: list[list[float]] = []  # per open call: [start, time spent in timed callees]

    def timed(fn, section):
        def run(*args, **kwargs):
            stack.append([time.perf_counter(), 0.0])
            try:
                return fn(*args, **kwargs)
            finally:
                start, inner = stack.pop()
                spent = time.perf_counter() - start
                totals[section] += spent - inner
                if stack:
                    stack[-1][1] += spent

        return run

    for section, names in SECTIONS.items():
        for module, owner, attr in names:
            mod = importlib.import_module(module)
            holder = getattr(mod, owner, None) if owner else mod
            if holder is not None and attr in vars(holder):
                setattr(holder, attr, timed(vars(holder)[attr], section))
    return totals


def run(domain: str, batch: int, simulations: int) -> dict:
    """One timed search in this process (after a warm-up): its row."""
    from jax import monitoring

    from experiments import results
    from experiments.bench_domains import problem_for
    from gtamp_jax import voot

    compile_s = [0.0]

    def listen(event: str, duration_secs: float, **kwargs) -> None:
        if event.startswith("/jax/core/compile/"):
            compile_s[0] += duration_secs

    monitoring.register_event_duration_secs_listener(listen)
    totals = _timers()
    problem = problem_for(domain, 0)
    voot.search(problem, 20, seed=1, batch=batch, **OURS)  # warm-up: another seed
    for k in totals:
        totals[k] = 0.0
    compile_s[0] = 0.0
    t0 = time.perf_counter()
    res = voot.search(problem, simulations, seed=0, batch=batch, **OURS)
    wall = time.perf_counter() - t0
    totals["tree and driver"] = wall - sum(totals.values())
    totals["compile"] = compile_s[0]  # inside the parts above, shown apart
    kappa = res.num_evaluations
    return {
        "domain": domain,
        "batch": batch,
        "simulations": simulations,
        "evaluations": kappa,
        "screened": res.num_screened,
        "best_return": res.best_return,
        "wall_s": round(wall, 3),
        "evaluations_per_s": kappa / wall,
        "ms_per_kappa": {k: round(1e3 * v / kappa, 3) for k, v in totals.items()},
        **results.provenance(),
    }


def whole(what: str, seed: int) -> dict:
    """One run end to end in this process: a 3000-simulation packing search, or a spec config's chain."""
    from experiments import results

    t0 = time.perf_counter()
    if what == "packing":
        from experiments.bench_domains import problem_for
        from gtamp_jax import voot

        problem = problem_for("packing", seed)
        res = voot.search(problem, 3000, seed=seed, **OURS)
        end = problem.replay(res.best_plan)[-1].state if res.best_plan else None
        row = {
            "best_return": res.best_return,
            "objects_placed": int(problem.num_placed(end)[0]) if end is not None else 0,
            "compile_s": res.compile_s,
        }
    else:
        from experiments import cli, planning

        cfg, raw, _ = cli.load("run", f"configs/planning/{what}.toml", [])
        out = planning.one_run(cfg, next(m for m in cfg.methods if m.label == "voot"), seed, raw)
        row = {"best_return": out["best_return"], "status": out["status"], "compile_s": out["compile_s"]}
    return {
        "part": "end to end",
        "what": what,
        "seed": seed,
        "total_s": time.perf_counter() - t0,
        **row,
        **results.provenance(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domains", nargs="*", default=["packing", "fetching"], choices=["packing", "fetching"])
    parser.add_argument("--batches", nargs="*", type=int, default=[1, 8, 32])
    parser.add_argument("--simulations", type=int, default=300)
    parser.add_argument("--tree", default=None, help="a checkout of other code to time (its rows name its commit)")
    parser.add_argument("--end-to-end", nargs="*", default=None, help="packing and spec_* configs, run whole")
    parser.add_argument("--seeds", type=int, default=3, help="end-to-end runs of each")
    parser.add_argument("--out", default="benchmarks/kappa/runs.jsonl")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    here = Path(__file__).resolve().parent.parent
    code = args.tree or str(here)
    env = {**os.environ, "PYTHONPATH": code, "GTAMP_JAX_CACHE": "off"}
    script = here / "experiments" / "bench_kappa.py"
    calls = (
        [f"b['whole']({w!r}, {seed})" for w in args.end_to_end for seed in range(args.seeds)]
        if args.end_to_end is not None
        else [f"b['run']({d!r}, {k}, {args.simulations})" for d in args.domains for k in args.batches]
    )
    for call in calls:
        snippet = (
            f"import json, runpy, sys; sys.path.insert(0, {code!r}); b = runpy.run_path({str(script)!r}); "
            f"print(json.dumps({call}))"
        )
        proc = subprocess.run(
            [sys.executable, "-c", snippet], capture_output=True, text=True, check=True, cwd=code, env=env
        )
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        with out.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(json.dumps({k: v for k, v in row.items() if not isinstance(v, dict)}))
    rows = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    write_section(Path(args.results), "kappa", summarise(rows))
    print(f"wrote {args.results}")
    return 0


def summarise(rows: list[dict]) -> str:
    whole_rows = [r for r in rows if r.get("part") == "end to end"]
    rows = [r for r in rows if r.get("part") != "end to end"]
    sections = [*SECTIONS, "tree and driver", "compile"]
    out = [
        "Command: `python -m experiments.bench_kappa` (and with `--tree` for the earlier commit's code). The "
        "library's VOOT with the reference's screening, root switching and `n_back` on the reference packing "
        "instance 0 and the fetching house; a fresh process per row, timed after a 20-simulation warm-up of "
        "another seed. Milliseconds per evaluated κ in each part (exclusive; compiles happen inside the parts "
        "and are shown apart too), evaluations per second and the ratio to the same commit's K = 1.",
        "",
        "| domain | commit (date) | K | simulations | κ evaluated | evaluations / s | × K = 1 | "
        + " | ".join(sections)
        + " |",
        "|---|---|---|---|---|---|---|" + "---|" * len(sections),
    ]
    for r in rows:
        base = next((x for x in rows if (x["domain"], x["commit"], x["batch"]) == (r["domain"], r["commit"], 1)), r)
        cells = " | ".join(f"{r['ms_per_kappa'].get(s, 0.0):.1f}" for s in sections)
        out.append(
            f"| {r['domain']} | {r['commit']} ({r['date']}) | {r['batch']} | {r['simulations']} | {r['evaluations']} "
            f"| {r['evaluations_per_s']:.1f} | {r['evaluations_per_s'] / base['evaluations_per_s']:.2f} | {cells} |"
        )
    if whole_rows:
        out += [
            "",
            "Command: `python -m experiments.bench_kappa --end-to-end packing spec_… --seeds N`: each run in a fresh "
            "process from building the problem to its answer, compiles included (persistent cache off).",
            "",
            "| run | commit (date) | seeds | seconds a run (mean, min–max) | compile s | result |",
            "|---|---|---|---|---|---|",
        ]
        for what, commit in dict.fromkeys((r["what"], r["commit"]) for r in whole_rows):
            mine = [r for r in whole_rows if (r["what"], r["commit"]) == (what, commit)]
            total = [r["total_s"] for r in mine]
            if what == "packing":
                boxes, ret = np.mean([r["objects_placed"] for r in mine]), np.mean([r["best_return"] for r in mine])
                result = f"{boxes:.1f} boxes, return {ret:.2f}"
            else:
                result = f"{sum(r['status'] == 'solved' for r in mine)}/{len(mine)} solved"
            out.append(
                f"| {what} | {commit} ({mine[0]['date']}) | {len(mine)} "
                f"| {np.mean(total):.1f} ({min(total):.1f}–{max(total):.1f}) "
                f"| {np.mean([r['compile_s'] for r in mine]):.1f} | {result} |"
            )
    return "\n".join(out)


if __name__ == "__main__":
    raise SystemExit(main())
