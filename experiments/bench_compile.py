"""Compile seconds against search seconds for the tree and sequence searches, first run and warm.

    python -m experiments.bench_compile [--budget 3000] [--out benchmarks/compile/runs.jsonl]

Each method runs twice in one fresh process on Griewank-10 (seeds 0 and 1): the first run pays every
compile its shapes need, the second none (`compile_s` 0 when no shape is new). Prints and appends one
row per run with the best return, so that a change to the padding can be checked draw for draw.
Rows of earlier commits stay in the file; the `compile` section of `benchmarks/RESULTS.md` shows every
commit's rows side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import jax

from experiments import bench, results
from experiments.bench_blackbox import write_section

METHODS = ("sequence", "voot", "voot K=8", "randdoot K=8", "doot K=8")


def run(method: str, budget: int) -> list[dict]:
    from envs.synthetic import Synthetic
    from gtamp_jax import sequence_search, voot

    problem = Synthetic("griewank", 10)
    rows = []
    for seed in (0, 1):
        t0 = time.perf_counter()
        if method == "sequence":
            res = sequence_search.search(problem, budget, seed=seed)
        else:
            name, _, k = method.partition(" K=")
            res = voot.search(problem, budget, seed=seed, config=voot.preset(name, batch=int(k or 1)))
        rows.append(
            {
                "method": method,
                "seed": seed,
                "budget": budget,
                "best_return": res.best_return,
                "compile_s": round(res.compile_s, 2),
                "search_s": round(res.wall_s, 2),
                "total_s": round(time.perf_counter() - t0, 2),
                **results.provenance(),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=3000)
    parser.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS)
    parser.add_argument("--out", default="benchmarks/compile/runs.jsonl")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    # earlier commits' rows stay, to compare with
    writer, _ = bench.resumable(Path(args.out), lambda r: (r["commit"], r["method"], r["seed"]), True)
    for method in args.methods:  # a fresh process per method, so that no compile is shared
        code = f"import json, experiments.bench_compile as b; print(json.dumps(b.run({method!r}, {args.budget})))"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        for row in json.loads(out.strip().splitlines()[-1]):
            writer.append(row)
            print(json.dumps({k: row[k] for k in ("method", "seed", "best_return", "compile_s", "search_s")}))
    command = f"python -m experiments.bench_compile --budget {args.budget} --methods {' '.join(args.methods)}"
    write_section(Path(args.results), "compile", summarise(writer.rows, command))
    print(f"wrote {args.results}")
    return 0


def summarise(rows: list[dict], command: str) -> str:
    out = [
        f"Command: `{command}` (once per commit shown). Machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"jax {jax.__version__}. Griewank-10, {rows[0]['budget']} simulations or evaluations; in one fresh process per "
        "method, seed 0 runs first (paying every compile) and seed 1 after it. Best returns equal across "
        "commits mean the same draws.",
        "",
        "| method | commit (date) | compile s, first run | search s, first run | search s, warm run | best return, "
        "seeds 0 / 1 |",
        "|---|---|---|---|---|---|",
    ]
    for method in dict.fromkeys(r["method"] for r in rows):
        for commit in dict.fromkeys(r["commit"] for r in rows if r["method"] == method):
            mine = {r["seed"]: r for r in rows if r["method"] == method and r["commit"] == commit}
            if set(mine) != {0, 1}:
                continue
            first, warm = mine[0], mine[1]
            out.append(
                f"| {method} | {commit} ({first['date']}) | {first['compile_s']:.1f} | {first['search_s']:.1f} | "
                f"{warm['search_s']:.1f} | {first['best_return']:.2f} / {warm['best_return']:.2f} |"
            )
    return "\n".join(out)


if __name__ == "__main__":
    raise SystemExit(main())
