"""Motion benchmark: what the planar broad phase, remembered edge verdicts and the pocket test buy a search.

    python -m experiments.bench_motion [--budget 400] [--mjx-budget 400] [--seed 4] [--fetching-budget 2000]
        [--pocket-budget 3000]

The same VOOT search on packing (batch 8, default settings) runs with the roadmap's broad phase and
without it (`Roadmap(broadphase=False)`: every configuration goes to the engine), side by side in one
process per engine, the two in alternating order. Then a VOOT search of fetching (seed 0, native
engine) runs with the roadmap remembering the edge verdicts of its last 64 obstacle layouts and with
it forgetting them (`Roadmap(remember=0)`). Last, VOOT on packing (seed 0, `--pocket-budget`
simulations) and on fetching (seed 0) with the roadmap's pocket test and without (`Roadmap(pockets=False)`:
a search still open after its lazy rounds sweeps every edge), the pairs in alternating order. The
answers must agree (same best return); the tables give wall seconds after compile, compile seconds,
configurations checked and those the engine saw.
Writes `OUT/motion.json` and the `motion` section of `benchmarks/RESULTS.md`.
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

from envs.fetching import Fetching
from envs.packing import Packing
from experiments.bench_blackbox import write_section
from gtamp_jax import voot


def measure(
    engine: str,
    broadphase: bool,
    budget: int,
    seed: int,
    domain: str = "packing",
    remember: int = 64,
    pockets: bool = True,
) -> dict:
    roadmap = {"broadphase": broadphase, "remember": remember, "pockets": pockets}
    problem = (
        Packing("tight", engine=engine, roadmap=roadmap)
        if domain == "packing"
        else Fetching("configs/problems/fetch_corridor.toml", engine=engine, roadmap=roadmap)
    )
    rm = problem.roadmap
    static_engine = rm.num_engine_checks
    t0 = time.perf_counter()
    res = voot.search(problem, budget, seed=seed, batch=8, omega=0.3)  # ω: the VOOT default these rows were made with
    wall = time.perf_counter() - t0
    return {
        "domain": domain,
        "engine": engine,
        "broadphase": broadphase,
        "remember": remember,
        "pockets": pockets,
        "budget": budget,
        "seed": seed,
        "best_return": res.best_return,
        "wall_s": wall,
        "compile_s": res.compile_s,
        "search_s": wall - res.compile_s,
        "checks": rm.num_checks - rm.static_checks,
        "engine_checks": rm.num_engine_checks - static_engine,
        "static_checks": rm.static_checks,
    }


def _row(r: dict, setting: str) -> str:
    return (
        f"| {r['engine']} | {r['budget']} | {setting} | {r['best_return']:.4f} | {r['search_s']:.1f} "
        f"| {r['compile_s']:.1f} | {r['checks']:,} | {r['engine_checks']:,} |"
    )


def _ratio(name: str, fast: dict, slow: dict) -> str:
    return (
        f"{name}: {slow['search_s'] / fast['search_s']:.1f}× faster search, "
        f"{slow['engine_checks'] / max(fast['engine_checks'], 1):.0f}× fewer engine checks, "
        f"same best return: {fast['best_return'] == slow['best_return']}."
    )


def summarise(rows: list[dict], command: str) -> str:
    pocket = [r for r in rows if r.get("part") == "pockets"]
    rows = [r for r in rows if r.get("part") != "pockets"]
    packing = [r for r in rows if r["domain"] == "packing"]
    fetching = [r for r in rows if r["domain"] == "fetching"]
    head = [
        "| engine | simulations | {} | best return | search s | compile s | checks | engine checks |",
        "|---|---|---|---|---|---|---|---|",
    ]
    out = [
        f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, "
        f"mujoco {mujoco.__version__}. One VOOT search (batch 8) per row; checks count configurations during "
        "the search (the roadmap's static build apart), engine checks those the broad phase left to the "
        "engine. Search seconds exclude compiles.",
        "",
        f"Broad phase on packing (seed {packing[0]['seed']}, remembered verdicts on):",
        "",
        head[0].format("broad phase"),
        head[1],
    ]
    out += [_row(r, "on" if r["broadphase"] else "off") for r in packing]
    for engine in dict.fromkeys(r["engine"] for r in packing):
        on = [r for r in packing if r["engine"] == engine and r["broadphase"]]
        off = [r for r in packing if r["engine"] == engine and not r["broadphase"]]
        if on and off:
            out += ["", _ratio(engine, on[0], off[0])]
    if fetching:
        out += [
            "",
            f"Remembered edge verdicts on fetching (seed {fetching[0]['seed']}, broad phase on):",
            "",
            head[0].format("layouts remembered"),
            head[1],
        ]
        out += [_row(r, str(r["remember"])) for r in fetching]
        kept = [r for r in fetching if r["remember"]]
        fresh = [r for r in fetching if not r["remember"]]
        if kept and fresh:
            out += ["", _ratio("remembered verdicts", kept[0], fresh[0])]
    if pocket:
        out += [
            "",
            "The pocket test (seed 0, native, broad phase on, 64 layouts remembered):",
            "",
            "| domain | simulations | pocket test | best return | search s | compile s | checks | engine checks |",
            "|---|---|---|---|---|---|---|---|",
        ]
        out += [_row(dict(r, engine=r["domain"]), "on" if r["pockets"] else "off") for r in pocket]
        for domain in dict.fromkeys(r["domain"] for r in pocket):
            on = [r for r in pocket if r["domain"] == domain and r["pockets"]]
            off = [r for r in pocket if r["domain"] == domain and not r["pockets"]]
            if on and off:
                out += ["", _ratio(f"pocket test, {domain}", on[0], off[0])]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=400)
    parser.add_argument("--mjx-budget", type=int, default=400)
    parser.add_argument("--seed", type=int, default=4)
    parser.add_argument("--fetching-budget", type=int, default=2000)
    parser.add_argument("--pocket-budget", type=int, default=3000)
    parser.add_argument("--out", default="benchmarks/motion")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    rows = []
    for engine, budget, order in (("mujoco", args.budget, (True, False)), ("mjx", args.mjx_budget, (False, True))):
        for broadphase in order:
            row = measure(engine, broadphase, budget, args.seed)
            print(
                f"{engine} broad phase {'on' if broadphase else 'off'}: return {row['best_return']:.4f}, "
                f"{row['search_s']:.1f} s search, {row['engine_checks']:,} engine checks",
                flush=True,
            )
            rows.append(row)
    for remember in (64, 0):
        row = measure("mujoco", True, args.fetching_budget, 0, domain="fetching", remember=remember)
        print(
            f"fetching, {remember} layouts remembered: return {row['best_return']:.4f}, {row['search_s']:.1f} s "
            "search, "
            f"{row['checks']:,} checks",
            flush=True,
        )
        rows.append(row)
    for domain, budget in (("packing", args.pocket_budget), ("fetching", args.fetching_budget)):
        for pockets in (True, False) if domain == "packing" else (False, True):
            row = dict(measure("mujoco", True, budget, 0, domain=domain, pockets=pockets), part="pockets")
            print(
                f"{domain}, pocket test {'on' if pockets else 'off'}: return {row['best_return']:.4f}, "
                f"{row['search_s']:.1f} s search, {row['checks']:,} checks",
                flush=True,
            )
            rows.append(row)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".motion.json.tmp"
    tmp.write_text(json.dumps(rows, indent=1))
    tmp.replace(out / "motion.json")
    command = (
        f"python -m experiments.bench_motion --budget {args.budget} --mjx-budget {args.mjx_budget} --seed {args.seed} "
        f"--fetching-budget {args.fetching_budget} --pocket-budget {args.pocket_budget}"
    )

    def order(r):
        return (
            "part" in r,
            r["domain"] != "packing",
            r["engine"] != "mujoco",
            not r["broadphase"],
            -r["remember"],
            not r["pockets"],
        )

    write_section(Path(args.results), "motion", summarise(sorted(rows, key=order), command))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
