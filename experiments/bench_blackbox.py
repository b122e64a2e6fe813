"""Black-box benchmark: VOO against uniform, DOO, SOO, GP-UCB and CMA-ES at the reference budgets.

    python -m experiments.bench_blackbox [--seeds 5] [--out benchmarks/blackbox]

Writes `OUT/runs.jsonl` (final values, times and a 50-point best-so-far curve per run; `--resume`
keeps the runs already there, so an interrupted benchmark loses nothing finished), one PNG of
curves per cell, and the tables of the `blackbox` section of `benchmarks/RESULTS.md`. Also times
the NumPy reference sampler side by side, one 1000-evaluation VOO run on Griewank-20, and one ask
of 1024 proposals against 5000 evaluated points in 20-D (compile reported apart).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments import plots, reference_voo, results
from gtamp_jax import VOO, maximize, objectives

OBJECTIVES = ("griewank", "rastrigin", "rosenbrock", "shekel", "ackley", "schwefel")
DIMS = (3, 10, 20)
METHODS = {
    "voo": ("voo", {}),
    "voo no model": ("voo", {"quadratic": 0.0}),
    "voo-rejection": ("voo", {"omega": 0.3, "quadratic": 0.5, "faces": False}),
    "voo ω=0.001": ("voo", {"omega": 0.001, "proposal": "centered_uniform", "quadratic": 0.0, "faces": False}),
    "voo-optimistic": (
        "voo",
        {"form": "optimistic", "omega": 0.001, "lam": 0.5, "mc_samples": 512, "quadratic": 0.0, "faces": False},
    ),
    "uniform": ("uniform", {}),
    "doo": ("doo", {}),
    "soo": ("soo", {}),
    "gpucb": ("gpucb", {}),
    "cmaes": ("cmaes", {}),
}
# The original implementation's VOO (ω = 0.001, centered uniform) at these budgets, with its source and
# settings, from benchmarks/original/blackbox.json.
TARGETS = {
    (cell.rsplit("-", 1)[0], int(cell.rsplit("-", 1)[1])): value
    for cell, value in json.loads(
        (Path(__file__).resolve().parents[1] / "benchmarks" / "original" / "blackbox.json").read_text()
    )["voo"].items()
}
REFERENCE_CELLS = (("griewank", 10), ("griewank", 20), ("rastrigin", 20), ("rosenbrock", 3), ("rosenbrock", 10))


def budget_of(name: str, dim: int) -> int:
    if dim == 3 or name == "griewank":
        return 500
    if name == "rosenbrock" or (name == "shekel" and dim == 20):
        return 5000
    return 1000


def runs_method(method: str, dim: int, budget: int) -> bool:
    return method != "gpucb" or (dim <= 10 and budget <= 1000)


def timing() -> dict:
    """Steady-state and compile seconds for the two speed targets."""
    obj = objectives.get("griewank", 20)
    maximize(obj.fn, obj.space, 1000, method="voo", seed=0)
    runs = [maximize(obj.fn, obj.space, 1000, method="voo", seed=s) for s in range(1, 6)]
    maximize(obj.fn, obj.space, 1000, method="voo", seed=0, quadratic=0.0)
    plain = [maximize(obj.fn, obj.space, 1000, method="voo", seed=s, quadratic=0.0) for s in range(1, 6)]
    first = maximize(jax.jit(objectives.griewank), obj.space, 1000, method="voo", seed=0)
    opt = VOO(obj.space, capacity=5000)
    key = jax.random.key(0)
    x = obj.space.sample(key, 5000)
    state = opt.tell(opt.init(), x, obj.fn(x))
    t0 = time.perf_counter()
    VOO._ask.lower(opt, key, state, n=1024).compile()
    ask_compile = time.perf_counter() - t0
    jax.block_until_ready(opt.ask(key, state, 1024))
    times = []
    for i in range(20):
        t0 = time.perf_counter()
        jax.block_until_ready(opt.ask(jax.random.fold_in(key, i), state, 1024))
        times.append(time.perf_counter() - t0)
    return {
        "run_wall_s": float(np.median([r.wall_s for r in runs])),
        "run_compile_s": first.compile_s,
        "plain_wall_s": float(np.median([r.wall_s for r in plain])),
        "ask_ms": 1e3 * float(np.median(times)),
        "ask_compile_s": ask_compile,
    }


def summarise(rows: list[dict], reference: list[dict], speed: dict, seeds: int, command: str) -> str:
    methods = list(METHODS)
    cells = list(dict.fromkeys((r["objective"], r["dim"], r["budget"]) for r in rows))
    made = {}
    for r in rows:
        made.setdefault((r.get("commit", "an earlier commit"), r.get("date", "an earlier date")), set()).add(
            r["method"]
        )
    out = [
        f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"jax {jax.__version__}, float32. {seeds} seeds per cell; mean ± 95% CI (Student t) of the final "
        "best value (higher is better; every maximum is 0 except Shekel's). Rows: "
        + "; ".join(f"{', '.join(sorted(m))} from {c} on {d}" for (c, d), m in sorted(made.items()))
        + ".",
        "",
        "DOO and SOO evaluate the box centre first, which is the optimum of Griewank, Rastrigin and Ackley "
        "with the reference bounds: their 0 there says nothing about search. "
        f"`voo` is the default (ω = {VOO.omega}, mixed chains, {VOO.quadratic:.0%} of the cell proposals "
        "along the local quadratic model's step, "
        "cell draws past the box moved onto its faces); `voo no model` the same without the model "
        "(`quadratic = 0`); `voo-rejection` the earlier default (ω = 0.3, quadratic 0.5, draws past the box "
        "rejected); "
        "`voo ω=0.001` is the reference's setting (centered-uniform chain, no model, rejection); "
        "`voo-optimistic` is the optimistic form (λ = 0.5, ω = 0.001, 512 Monte-Carlo "
        "samples for the radii, no model, rejection). Schwefel, "
        "deceptive, is added to the reference's five. GP-UCB runs where d ≤ 10 and the budget ≤ 1000.",
        "",
        "| cell | budget | " + " | ".join(methods) + " |",
        "|---|---|" + "---|" * len(methods),
    ]
    by = {}
    for r in rows:
        by.setdefault((r["objective"], r["dim"], r["method"]), []).append(r)
    for name, dim, budget in cells:
        line = [f"{name}-{dim}", str(budget)]
        for m in methods:
            mine = by.get((name, dim, m))
            if not mine:
                line.append("—")
                continue
            line.append(results.cell([r["best_y"] for r in mine]))
        out.append("| " + " | ".join(line) + " |")
    out += [
        "",
        "Wall seconds per run after compile (compile seconds, once per cell, in brackets):",
        "",
        "| cell | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for name, dim, _ in cells:
        line = [f"{name}-{dim}"]
        for m in methods:
            mine = by.get((name, dim, m))
            if not mine:
                line.append("—")
                continue
            line.append(f"{np.mean([r['wall_s'] for r in mine]):.3f} ({np.sum([r['compile_s'] for r in mine]):.1f})")
        out.append("| " + " | ".join(line) + " |")
    out += [
        "",
        "Against the original implementation's VOO (ω = 0.001, centered uniform; its figures and their source "
        "in `benchmarks/original/blackbox.json`). `numpy reference` is that sampler re-run here, one candidate "
        "at a time, with its seconds per run beside ours:",
        "",
        "| cell | budget | original's result | voo | voo no model | voo ω=0.001 | voo-optimistic | numpy reference | "
        "reference s/run | voo ω=0.001 s/run | speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (name, dim), target in TARGETS.items():
        budget = budget_of(name, dim)
        cols = []
        for m in ("voo", "voo no model", "voo ω=0.001", "voo-optimistic"):
            cols.append(results.cell([r["best_y"] for r in by.get((name, dim, m), [])]))
        ref = [r for r in reference if r["objective"] == name and r["dim"] == dim]
        ours = np.mean([r["wall_s"] for r in by.get((name, dim, "voo ω=0.001"), [])])
        if ref:
            ref_s = np.mean([r["wall_s"] for r in ref])
            cols += [
                results.cell([r["best_y"] for r in ref]),
                f"{ref_s:.2f}",
                f"{ours:.3f}",
                f"{ref_s / ours:.0f}×",
            ]
        else:
            cols += ["not run", "—", f"{ours:.3f}", "—"]
        out.append(f"| {name}-{dim} | {budget} | {target} | " + " | ".join(cols) + " |")
    out += [
        "",
        "Speed targets (VOO defaults, JAX objective):",
        "",
        "| what | steady state | compile | target |",
        "|---|---|---|---|",
        f"| 1000-evaluation run, Griewank-20 | {speed['run_wall_s']:.3f} s | {speed['run_compile_s']:.2f} s | < 0.3 s "
        "|",
        f"| the same without the model (`quadratic = 0`), same run | {speed['plain_wall_s']:.3f} s | — | — |",
        f"| one ask of 1024 proposals, 20-D, 5000 points | {speed['ask_ms']:.1f} ms | {speed['ask_compile_s']:.2f} s "
        "| < 50 ms |",
    ]
    return "\n".join(out)


def write_section(path: Path, name: str, body: str) -> None:
    """Replace (or add) the `name` section of the shared results file, keeping the others."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    text = path.read_text() if path.exists() else "# Benchmark results\n"
    block = f"{start}\n## {name}\n\n{body}\n{end}"
    if start in text:
        text = re.sub(re.escape(start) + r".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", default="benchmarks/blackbox")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    parser.add_argument("--resume", action="store_true", help="keep the runs already in OUT and run the rest")
    parser.add_argument(
        "--methods", nargs="+", choices=list(METHODS), help="with --resume, run these columns again and keep the rest"
    )
    args = parser.parse_args(argv)
    if args.methods and not args.resume:
        parser.error("--methods runs some columns again beside the kept ones: it needs --resume")
    out = Path(args.out)
    done = {}
    if args.resume and (out / "runs.jsonl").exists():
        done = {
            (r["objective"], r["dim"], r["method"], r["seed"]): r
            for r in results.read(out / "runs.jsonl")
            if not args.methods or r["method"] not in args.methods
        }
    writer = results.Writer(out / "runs.jsonl")
    for name in OBJECTIVES:
        for dim in DIMS:
            obj = objectives.get(name, dim)
            budget = budget_of(name, dim)
            for label, (method, options) in METHODS.items():
                if not runs_method(method, dim, budget):
                    continue
                for seed in range(args.seeds):
                    if (name, dim, label, seed) in done:
                        writer.append(done[(name, dim, label, seed)])
                        continue
                    res = maximize(obj.fn, obj.space, budget, method=method, seed=seed, **options)
                    keep = np.unique(np.linspace(0, budget - 1, 50).astype(int))
                    writer.append(
                        {
                            "objective": name,
                            "dim": dim,
                            "budget": budget,
                            "method": label,
                            "seed": seed,
                            "best_y": res.best_y,
                            "wall_s": res.wall_s,
                            "compile_s": res.compile_s,
                            "curve_at": keep.tolist(),
                            "history": res.history[keep].tolist(),
                            "num_nonfinite": res.num_nonfinite,
                            **results.provenance(),
                        }
                    )
                    print(f"{name}-{dim} {label} seed {seed}: {res.best_y:.4g} in {res.wall_s:.3f} s", flush=True)
            plots.best_so_far(
                [r for r in writer.rows if r["objective"] == name and r["dim"] == dim],
                out / f"{name}{dim}.png",
                title=f"{name}-{dim}, budget {budget}",
            )
    reference = results.Writer(out / "reference.jsonl")
    finished = {}
    if args.resume and (out / "reference.jsonl").exists():
        finished = {(r["objective"], r["dim"], r["seed"]): r for r in results.read(out / "reference.jsonl")}
    for name, dim in REFERENCE_CELLS:
        obj = objectives.get(name, dim)
        scalar = jax.jit(lambda x, fn=obj.fn: fn(x[None])[0])

        def f(x, scalar=scalar):
            return float(scalar(jnp.asarray(x, jnp.float32)))

        for seed in range(args.seeds):
            if (name, dim, seed) in finished:
                reference.append(finished[(name, dim, seed)])
                continue
            best, _, wall = reference_voo.maximize(f, obj.space.lo, obj.space.hi, budget_of(name, dim), seed=seed)
            reference.append({"objective": name, "dim": dim, "seed": seed, "best_y": best, "wall_s": wall})
            print(f"reference {name}-{dim} seed {seed}: {best:.4g} in {wall:.2f} s", flush=True)
    speed = timing()
    command = f"python -m experiments.bench_blackbox --seeds {args.seeds}" + (
        " --resume --methods " + " ".join(f"'{m}'" for m in args.methods) if args.methods else ""
    )
    write_section(
        Path(args.results), "blackbox", summarise(writer.rows, reference.rows, speed, args.seeds, command.strip())
    )
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
