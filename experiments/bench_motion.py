"""Motion benchmark: what the planar broad phase buys a packing search, on both engines.

    python -m experiments.bench_motion [--budget 400] [--mjx-budget 400] [--seed 4]

The same VOOT search on packing (batch 8, default settings) runs with the roadmap's broad phase and
without it (`Roadmap(broadphase=False)`: every configuration goes to the engine), side by side in one
process per engine, the two in alternating order. The answers must agree (same best return); the
table gives wall seconds after compile, compile seconds, configurations checked and those the engine
saw. Writes `OUT/motion.json` and the `motion` section of `benchmarks/RESULTS.md`.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax
import mujoco

from envs.packing import Packing
from experiments.bench_blackbox import write_section
from gtamp_jax import voot


def measure(engine: str, broadphase: bool, budget: int, seed: int) -> dict:
    problem = Packing(engine=engine, roadmap={"broadphase": broadphase})
    rm = problem.roadmap
    static_engine = rm.num_engine_checks
    t0 = time.perf_counter()
    res = voot.search(problem, budget, seed=seed, batch=8)
    wall = time.perf_counter() - t0
    return {"engine": engine, "broadphase": broadphase, "budget": budget, "seed": seed, "best_return": res.best_return,
            "wall_s": wall, "compile_s": res.compile_s, "search_s": wall - res.compile_s,
            "checks": rm.num_checks - rm.static_checks, "engine_checks": rm.num_engine_checks - static_engine,
            "static_checks": rm.static_checks}


def summarise(rows: list[dict], command: str) -> str:
    out = [f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, "
           f"mujoco {mujoco.__version__}. One VOOT search of packing (batch 8, seed {rows[0]['seed']}) per row; "
           "checks count configurations during the search (the roadmap's static build apart), engine checks "
           "those the broad phase left to the engine. Search seconds exclude compiles.", "",
           "| engine | simulations | broad phase | best return | search s | compile s | checks | engine checks |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['engine']} | {r['budget']} | {'on' if r['broadphase'] else 'off'} | {r['best_return']:.4f} "
                   f"| {r['search_s']:.1f} | {r['compile_s']:.1f} | {r['checks']:,} | {r['engine_checks']:,} |")
    for engine in dict.fromkeys(r["engine"] for r in rows):
        on = [r for r in rows if r["engine"] == engine and r["broadphase"]]
        off = [r for r in rows if r["engine"] == engine and not r["broadphase"]]
        if on and off:
            out.append("")
            out.append(f"{engine}: {off[0]['search_s'] / on[0]['search_s']:.1f}× faster search, "
                       f"{off[0]['engine_checks'] / max(on[0]['engine_checks'], 1):.0f}× fewer engine checks, "
                       f"same best return: {on[0]['best_return'] == off[0]['best_return']}.")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=400)
    parser.add_argument("--mjx-budget", type=int, default=400)
    parser.add_argument("--seed", type=int, default=4)
    parser.add_argument("--out", default="benchmarks/motion")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    rows = []
    for engine, budget, order in (("mujoco", args.budget, (True, False)), ("mjx", args.mjx_budget, (False, True))):
        for broadphase in order:
            row = measure(engine, broadphase, budget, args.seed)
            print(f"{engine} broad phase {'on' if broadphase else 'off'}: return {row['best_return']:.4f}, "
                  f"{row['search_s']:.1f} s search, {row['engine_checks']:,} engine checks", flush=True)
            rows.append(row)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".motion.json.tmp"
    tmp.write_text(json.dumps(rows, indent=1))
    tmp.replace(out / "motion.json")
    command = f"python -m experiments.bench_motion --budget {args.budget} --mjx-budget {args.mjx_budget} --seed {args.seed}"
    write_section(Path(args.results), "motion", summarise(sorted(rows, key=lambda r: (r["engine"] != "mujoco", not r["broadphase"])), command))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
