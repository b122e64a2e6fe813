"""Compile seconds against search seconds for the tree and sequence searches, first run and warm.

    python -m experiments.bench_compile [--budget 3000] [--out benchmarks/compile/runs.jsonl]

Each method runs twice in one fresh process on Griewank-10 (seeds 0 and 1): the first run pays every
compile its shapes need, the second none (`compile_s` 0 when no shape is new). Prints and appends one
row per run with the best return, so that a change to the padding can be checked draw for draw.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from experiments import results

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
    args = parser.parse_args(argv)
    writer = results.Writer(Path(args.out))
    for row in results.read(Path(args.out)) if Path(args.out).exists() else []:
        writer.rows.append(row)  # earlier commits' rows stay, to compare with
    for method in args.methods:  # a fresh process per method, so that no compile is shared
        code = f"import json, experiments.bench_compile as b; print(json.dumps(b.run({method!r}, {args.budget})))"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        for row in json.loads(out.strip().splitlines()[-1]):
            writer.append(row)
            print(json.dumps({k: row[k] for k in ("method", "seed", "best_return", "compile_s", "search_s")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
