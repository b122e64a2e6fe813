"""Compiles per search, end to end: what a first search compiles, what later ones do, and what batches pay.

    python -m experiments.bench_compile [--parts seeds warm pool throughput] [--out benchmarks/compile/runs.jsonl]

`seeds`: in one fresh process per (problem, K), with the persistent cache off, a first search (seed 0)
and then two more (seed 1 at the same budget, seed 2 at half of it), each row with the programs JAX
compiled (its own compile events, `gtamp_jax.compiles`), their seconds and the search seconds. Problems:
the six-step Griewank-10 chain at K = 1, 8 and 32, the reference packing and fetching at the library's
VOOT with the reference's screening and root switching (the `voot (ours) + n_back` options), and the
doorway spec solved by its chain. `warm`: the first search again in two fresh processes sharing a
persistent cache in a new folder, the second reading every program back. `pool`: what the VOO kernel's
pool costs, 1500-simulation searches of the chain (seeds 1-5) reading a pool sized for 1500 simulations
and one sized for ten times as many in turn, in one process (memory, median search seconds, answers).
`throughput`: ten seeds of the chain in one process at K = 1 (1500 simulations) and K = 32 (the same,
and ten times as many so that it runs as long as K = 1), end to end (compiles included) and at K = 1's
seconds of each seed (compiles included on both sides). Every row is appended to OUT with its commit;
the `compile` section of `benchmarks/RESULTS.md` shows the rows of the newest commit that made each part.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from experiments import bench, results
from experiments.bench_blackbox import write_section

CHAIN = "chain"  # the six-step Griewank-10 chain
BUDGETS = {CHAIN: 1500, "packing": 60, "fetching": 60, "doorway": 300}
SEEDS = {CHAIN: (1, 8, 32), "packing": (1, 8), "fetching": (1, 8), "doorway": (8,)}
OURS = {"attempts": 50, "n_switch": 10, "n_back": 50}  # the library's VOOT with the reference's screening


def _search(problem: str, batch: int, budget: int, seed: int) -> dict:
    """One search of `problem` in this process: its row (compiles from JAX's events)."""
    from gtamp_jax import compiles

    t0 = time.perf_counter()
    with compiles.counting() as built:
        if problem == "doorway":
            from experiments import cli, planning

            cfg, raw, _ = cli.load("run", "configs/planning/spec_doorway.toml", [f"budget={budget}"])
            method = next(m for m in cfg.methods if m.label == "voot")
            out = planning.one_run(cfg, method, seed, raw)
            best, search_s = out["best_return"], out["wall_s"]
        else:
            from gtamp_jax import voot

            res = voot.search(_problem(problem, seed), budget, seed=seed, batch=batch, **_options(problem))
            best, search_s = res.best_return, res.wall_s
    return {
        "problem": problem,
        "batch": batch,
        "budget": budget,
        "seed": seed,
        "best_return": float(best),
        "num_compiles": built.compiled,
        "num_cache_hits": built.cache_hits,
        "compile_s": round(built.seconds, 3),
        "search_s": round(search_s, 3),
        "total_s": round(time.perf_counter() - t0, 3),
    }


def _problem(name: str, seed: int):
    if name == CHAIN:
        from envs.synthetic import Synthetic

        return Synthetic("griewank", 10, horizon=6)
    from experiments.bench_domains import problem_for

    return problem_for(name, seed)


def _options(name: str) -> dict:
    return {} if name == CHAIN else dict(OURS)


def seeds_part(problem: str, batch: int) -> list[dict]:
    """A fresh process's first three searches of `problem` at K = `batch` (the caller runs it in one)."""
    budget = BUDGETS[problem]
    plan = [(0, budget), (1, budget), (2, budget // 2)]
    return [{"part": "seeds", "order": i, **_search(problem, batch, b, s)} for i, (s, b) in enumerate(plan)]


def throughput_part() -> list[dict]:
    """Ten seeds of the chain in this process at K = 1, then at K = 32 at the same budget and at ten times it."""
    from envs.synthetic import Synthetic
    from gtamp_jax import compiles, voot

    problem, budget, rows = Synthetic("griewank", 10, horizon=6), BUDGETS[CHAIN], []
    for batch, scale in ((1, 1), (32, 1), (32, 10)):
        for seed in range(10):
            t0 = time.perf_counter()
            with compiles.counting() as built:
                res = voot.search(problem, budget * scale, seed=seed, batch=batch)
            rows.append(
                {
                    "part": "throughput",
                    "problem": CHAIN,
                    "batch": batch,
                    "budget": budget * scale,
                    "seed": seed,
                    "best_return": res.best_return,
                    "num_compiles": built.compiled,
                    "compile_s": round(built.seconds, 3),
                    "total_s": round(time.perf_counter() - t0, 3),
                    "history": res.history.tolist(),
                    "seconds": (res.seconds + built.seconds).tolist(),  # compiles counted as if all came first
                }
            )
    return rows


POOLS = (2048, 16384)  # the pool a 1500-simulation search sizes for itself, and a 15000-simulation one's


def pool_part(batch: int) -> list[dict]:
    """The pool's cost side by side in one process: 1500-simulation searches of the chain (seeds 1-5)
    whose VOO kernel reads archives from a pool of each size in `POOLS` in turn (the larger is what a
    smaller search after a 15000-simulation one reads), after one search at each size compiled both:
    their median search seconds, their best returns and the pool's size."""
    from envs.synthetic import Synthetic
    from gtamp_jax import proposers, voot

    problem = Synthetic("griewank", 10, horizon=6)

    def search(rows: int, budget: int, seed: int) -> voot.SearchResult:
        for shape in proposers._POOLS:
            proposers._POOLS[shape] = rows
        return voot.search(problem, budget, seed=seed, batch=batch)

    for rows in POOLS:
        search(rows, 300, 0)
    runs: dict[int, list] = {rows: [] for rows in POOLS}
    for seed in range(1, 6):
        for rows in POOLS:
            runs[rows].append(search(rows, BUDGETS[CHAIN], seed))
    out = []
    for rows, mine in runs.items():
        seconds = [round(r.wall_s, 3) for r in mine]
        out.append(
            {
                "part": "pool",
                "problem": CHAIN,
                "batch": batch,
                "budget": BUDGETS[CHAIN],
                "seeds": [1, 5],
                "pool_rows": rows,
                "pool_bytes": rows * (mine[0].tree.kappa_dim + 2) * 4,  # points, values and quantiles, float32
                "num_compiles": sum(r.num_compiles for r in mine),
                "search_s": float(np.median(seconds)),
                "search_s_each": seconds,
                "best_returns": [r.best_return for r in mine],
            }
        )
    return out


def _fresh(code: str, env: dict | None = None) -> list[dict]:
    """The rows a snippet prints (one JSON list on its last line) in a fresh Python process."""
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env={**os.environ, **(env or {})}
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="*", default=["seeds", "warm", "pool", "throughput"])
    parser.add_argument("--problems", nargs="*", default=list(BUDGETS), choices=list(BUDGETS))
    parser.add_argument("--out", default="benchmarks/compile/runs.jsonl")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    writer, _ = bench.resumable(
        Path(args.out), lambda r: (r["commit"], r.get("part"), r.get("problem"), r.get("seed")), True
    )
    extra = results.provenance()
    off = {"GTAMP_JAX_CACHE": "off"}
    prelude = "import json, experiments.bench_compile as b; "
    if "seeds" in args.parts:
        for problem in args.problems:
            for batch in SEEDS[problem]:
                for row in _fresh(prelude + f"print(json.dumps(b.seeds_part({problem!r}, {batch})))", off):
                    writer.append(row | extra)
                    print(json.dumps({k: row[k] for k in ("problem", "batch", "seed", "num_compiles", "compile_s")}))
    if "warm" in args.parts:
        with tempfile.TemporaryDirectory() as folder:
            for problem in args.problems:
                batch = max(SEEDS[problem])
                code = (
                    "import json, experiments.bench_compile as b; from gtamp_jax import compiles; "
                    f"compiles.use_persistent_cache({folder!r}); "
                    f"print(json.dumps([b._search({problem!r}, {batch}, {BUDGETS[problem]}, 0)]))"
                )
                for order in (0, 1):  # the cache filled, then read back
                    (row,) = _fresh(code)
                    writer.append({"part": "warm", "order": order, **row} | extra)
                    print(json.dumps({k: row[k] for k in ("problem", "batch", "num_compiles", "compile_s")}))
    if "pool" in args.parts:
        for batch in (1, 32):
            for row in _fresh(prelude + f"print(json.dumps(b.pool_part({batch})))", off):
                writer.append(row | extra)
                print(json.dumps({k: row[k] for k in ("batch", "pool_rows", "search_s", "search_s_each")}))
    if "throughput" in args.parts:
        for row in _fresh(prelude + "print(json.dumps(b.throughput_part()))", off):
            writer.append(row | extra)
    command = "python -m experiments.bench_compile"
    write_section(Path(args.results), "compile", summarise(writer.rows, command))
    print(f"wrote {args.results}")
    return 0


def _newest(rows: list[dict], part: str) -> list[dict]:
    """The rows of `part` from the commit that made it last (rows are kept in the order they were run)."""
    mine = [r for r in rows if r.get("part") == part]
    if not mine:
        return []
    last = mine[-1]["commit"]
    return [r for r in mine if r["commit"] == last]


def at_seconds(row: dict, seconds: float) -> float:
    """The best return a run had after `seconds` (its compiles counted first)."""
    done = np.flatnonzero(np.asarray(row["seconds"]) <= seconds)
    return float(np.asarray(row["history"])[done[-1]]) if len(done) else -np.inf


def summarise(rows: list[dict], command: str) -> str:
    rows = results.committed(rows, "compile")
    out = []
    seeds = _newest(rows, "seeds")
    if seeds:
        r0 = seeds[0]
        out += [
            f"Command: `{command} --parts seeds` at {r0['commit']} ({r0['date']}), {r0.get('cpu', '')}, 2 cores. "
            "One fresh process per row, persistent cache off: a first search (seed 0), then seed 1 at the same "
            "budget and seed 2 at half of it. Compiles are JAX's own compile events; seconds are tracing, "
            "lowering and compiling.",
            "",
            "| problem | K | budget | first search: compiles | compile s | search s | seed 1: compiles "
            "| seed 2 (half budget): compiles |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for problem, batch in dict.fromkeys((r["problem"], r["batch"]) for r in seeds):
            mine = sorted(
                (r for r in seeds if (r["problem"], r["batch"]) == (problem, batch)), key=lambda r: r["order"]
            )
            first = mine[0]
            out.append(
                f"| {problem} | {batch} | {first['budget']} | {first['num_compiles']} | {first['compile_s']:.2f} "
                f"| {first['search_s']:.2f} | {mine[1]['num_compiles']} | {mine[2]['num_compiles']} |"
            )
    warm = _newest(rows, "warm")
    if warm:
        out += [
            "",
            f"Command: `{command} --parts warm` at {warm[0]['commit']} ({warm[0]['date']}): the first search in a "
            "fresh process that fills a new persistent "
            "cache, then in another fresh process that reads it.",
            "",
            "| problem | K | cold: compiles | compile s | warm: compiles | programs read back | compile s |",
            "|---|---|---|---|---|---|---|",
        ]
        for problem in dict.fromkeys(r["problem"] for r in warm):
            cold, hot = (next(r for r in warm if r["problem"] == problem and r["order"] == o) for o in (0, 1))
            out.append(
                f"| {problem} | {cold['batch']} | {cold['num_compiles']} | {cold['compile_s']:.2f} "
                f"| {hot['num_compiles']} | {hot['num_cache_hits']} | {hot['compile_s']:.2f} |"
            )
    pool = _newest(rows, "pool")
    if pool:
        out += [
            "",
            f"Command: `{command} --parts pool` at {pool[0]['commit']} ({pool[0]['date']}): what the VOO kernel's "
            "pool costs. In one fresh process per K, "
            f"{pool[0]['budget']}-simulation searches of seeds 1-5 read their archives from a pool of each size "
            "in turn, after a 300-simulation search at each (seconds exclude compiles).",
            "",
            "| K | pool rows | pool MB | seeds 1-5: compiles | median search s | best return (mean) |",
            "|---|---|---|---|---|---|",
        ]
        for r in pool:
            out.append(
                f"| {r['batch']} | {r['pool_rows']} | {r['pool_bytes'] / 1e6:.2f} "
                f"| {r['num_compiles']} | {r['search_s']:.2f} | {np.mean(r['best_returns']):.1f} |"
            )
    runs = _newest(rows, "throughput")
    if runs:
        one = {r["seed"]: r for r in runs if r["batch"] == 1}
        out += [
            "",
            f"Command: `{command} --parts throughput` at {runs[0]['commit']} ({runs[0]['date']}): ten seeds of the "
            "chain in one process, one after another, "
            "end to end (compiles included); best return at equal simulations, and at K = 1's seconds of the "
            "same seed (compiles counted on both sides).",
            "",
            "| K | simulations per run | end-to-end s (10 runs) | compile s | simulations / s | × K = 1 "
            "| mean best return | at K = 1's seconds |",
            "|---|---|---|---|---|---|---|---|",
        ]
        base = sum(r["budget"] for r in one.values()) / sum(r["total_s"] for r in one.values())
        for batch, budget in dict.fromkeys((r["batch"], r["budget"]) for r in runs):
            mine = [r for r in runs if (r["batch"], r["budget"]) == (batch, budget)]
            total = sum(r["total_s"] for r in mine)
            rate = sum(r["budget"] for r in mine) / total
            equal = np.mean([at_seconds(r, one[r["seed"]]["total_s"]) for r in mine])
            out.append(
                f"| {batch} | {budget} | {total:.1f} | {sum(r['compile_s'] for r in mine):.1f} | {rate:.0f} "
                f"| {rate / base:.1f} | {np.mean([r['best_return'] for r in mine]):.1f} | {equal:.1f} |"
            )
    return "\n".join(out)


if __name__ == "__main__":
    raise SystemExit(main())
