"""Generated specs solved by subproblems: how often the chain solves a spec it was never tuned on.

    python -m experiments.bench_generated [--objects 5 10 20 30] [--specs 50] [--first-seed 1000]
        [--jobs 2] [--resume]

Each spec comes from `envs.generate` (seed s, M task objects; written to `OUT/specs/`); seeds from 1000 on
are evaluation seeds, those below it are for tuning, so the two never overlap. Every spec is solved by the
library's chain with VOOT on every subproblem, as `configs/planning/spec_three_regions.toml` runs it
(batch 8, ω 0.3, stop at the first goal, 1000 simulations per subproblem), in its own worker process; each
finished row is appended to `OUT/runs.jsonl`. Writes the `generated` section of `benchmarks/RESULTS.md`:
per size class, specs solved, operations against the chain's bound, the witness's plan and the geometric
bound, seconds per spec end to end (compiles included), and each failure's subproblem and reason.
"""

from __future__ import annotations

import argparse
import collections
import tomllib
from pathlib import Path

import numpy as np

from experiments import bench, results
from experiments.bench_blackbox import write_section

CONFIG = "configs/planning/spec_three_regions.toml"
SIZES = (5, 10, 20, 30)


def one_run(out: str, seed: int, objects: int) -> dict:
    """The chain's run on generated spec (seed, objects), with the witness's and the geometric bound's counts."""
    from envs import bound, generate, spec
    from experiments import planning
    from experiments.config import from_dict

    path = Path(out) / "specs" / f"seed{seed}-objects{objects}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    witness = generate.write(seed, objects, path)
    raw = tomllib.loads(Path(CONFIG).read_text())
    raw["problem"]["spec"] = str(path)
    raw["methods"] = [m for m in raw["methods"] if m["label"] == "voot"]
    cfg = from_dict(planning.PlanningConfig, raw)
    row = planning.one_run(cfg, cfg.methods[0], 0, raw)
    geometric = bound.geometric_bound(spec.load(path))
    return row | {
        "spec_seed": seed,
        "task_objects": objects,
        "tightness": witness.tightness,
        "witness_operations": witness.operations,
        "geometric_bound": geometric.operations,
    }


def summarise(rows: list[dict], command: str) -> str:
    rows = results.committed(rows, "generated")
    out = [
        f"Command: `{command}`. Rows from commits {', '.join(sorted({r['commit'] for r in rows}))} on "
        f"{', '.join(sorted({r['date'] for r in rows}))}. Specs from `envs.generate`, evaluation seeds "
        f"{min(r['spec_seed'] for r in rows)}–{max(r['spec_seed'] for r in rows)}; VOOT on every subproblem as "
        "`spec_three_regions` runs it. Operations over the solved specs: against the chain's bound (its own "
        "plans), the witness's plan (an upper bound on the fewest) and the geometric bound (every plan); "
        "seconds per spec end to end, compiles included.",
        "",
        "| task objects | specs | solved | solved by slots (roomy, snug, tight) | ops ≤ chain's bound + 2 | ops (mean) "
        "| chain's bound | witness | geometric bound | median s / spec | failures (subproblem: reason) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in sorted({r["task_objects"] for r in rows}):
        mine = [r for r in rows if r["task_objects"] == m]
        solved = [r for r in mine if r["status"] == "solved"]
        near = [r for r in solved if r.get("operations_gap") is not None and r["operations_gap"] <= 2]
        fails = collections.Counter(_failure(r["failure"]) for r in mine if r["status"] != "solved")
        said = "; ".join(f"{k} ({v})" for k, v in fails.most_common(3)) or "–"

        def mean(key: str, sel: list[dict]) -> str:
            return f"{np.mean([r[key] for r in sel]):.1f}" if sel else "–"

        kinds = ", ".join(
            f"{sum(r['tightness'] == k for r in solved)}/{sum(r['tightness'] == k for r in mine)}"
            for k in ("roomy", "snug", "tight")
        )
        out.append(
            f"| {m} | {len(mine)} | {len(solved)} ({len(solved) / len(mine):.0%}) | {kinds} | "
            f"{len(near)}/{len(solved)} | {mean('num_operations', solved)} | {mean('operations_bound', solved)} | "
            f"{mean('witness_operations', solved)} | {mean('geometric_bound', solved)} | "
            f"{np.median([r['total_s'] for r in mine]):.1f} | {said} |"
        )
    return "\n".join(out)


def _failure(text: str) -> str:
    """A failure as its subproblem's kind and the reason's gist."""
    kind = text.split("(")[0]
    if "left no room" in text:
        return f"{kind}: every placement tried left no room for the objects after it"
    if "place(next, yard) failed" in text:
        return f"{kind}: an obstacle found no parking"
    return f"{kind}: {text.split(': ', 1)[-1][:80]}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", type=int, default=list(SIZES))
    parser.add_argument("--specs", type=int, default=50, help="specs per size class")
    parser.add_argument("--first-seed", type=int, default=1000, help="evaluation seeds start here (tuning: below)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/generated")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    if args.first_seed < 1000:
        raise SystemExit("bench_generated: --first-seed below 1000 draws tuning seeds; evaluation starts at 1000")
    out = Path(args.out)
    writer, done = bench.resumable(out / "runs.jsonl", lambda r: (r["spec_seed"], r["task_objects"]), args.resume)
    jobs = [
        (str(out), s, m)
        for m in args.objects
        for s in range(args.first_seed, args.first_seed + args.specs)
        if (s, m) not in done
    ]
    bench.run_all(
        one_run,
        jobs,
        args.jobs,
        writer,
        lambda r: (
            f"seed {r['spec_seed']} objects {r['task_objects']}: {r['status']} {r['num_operations']} ops "
            f"(bound {r['operations_bound']}, witness {r['witness_operations']}) in {r['total_s']:.1f} s"
        ),
    )
    command = (
        f"python -m experiments.bench_generated --objects {' '.join(map(str, args.objects))} --specs {args.specs} "
        f"--first-seed {args.first_seed} --jobs {args.jobs}"
    )
    write_section(Path(args.results), "generated", summarise(writer.rows, command))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
