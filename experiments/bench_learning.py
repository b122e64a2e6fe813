"""Learning-guided VOOT (`docs/learning.md`): learned models on held-out instances, and two questions.

    python -m experiments.bench_learning [--checkpoints results/learning] [--seeds 10] [--jobs 2]
        [--domains tracking fetching packing] [--parts heldout questions]

`heldout`: on instances 1001.. of each domain (never trained or validated on; `gtamp train
configs/learning/DOMAIN.toml` makes the checkpoints under `--checkpoints/DOMAIN`), VOOT without
learning, with π_θ only (p ∈ {0.1, 0.3, 0.5}: the probability of VOO's own proposal), with Q_α only
(q ∈ {0.1, 0.5, 0.9}: the weight of the Monte-Carlo value), and with both (every p × q): simulations
and seconds to the first complete plan and return at the budget. `questions`: on the tracking domain,
where the optimal κ of every state and the optimal Q are known, (1) a policy with error δ (the
optimum plus Gaussian noise of std δ on the unit cube) mixed with VOO at probability p, and (2) Q*
with error δ (a deterministic perturbation of at most δ × the best one-step reward) blended at q: regret (the
optimal return minus the best found) vs simulations, and
its empirical rate — the slope of log regret against log simulations over the second half of the
budget. Question 2 runs on tracking with a trap (`envs.tracking`: the best rewards of a step doom the
plan's last step), because without one Q* ranks siblings exactly as their rewards do and a perfect Q
can change no greedy choice. Question seeds start at `QUESTION_SEEDS`; seeds 0–4 chose the trap.
`--parts questions` reruns the questions alone (no checkpoints needed), keeping `OUT/heldout.jsonl`.
Writes `OUT/*.jsonl`, PNGs and the `learning` section of `benchmarks/RESULTS.md`.
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import jax
import numpy as np

from experiments import bench, plots, results
from experiments.bench_blackbox import write_section
from experiments.planning import curve

BATCH = 1  # tracking and the questions: the sequential algorithm
OMEGA = 0.3  # VOO's ω in VOOT, the library default when these tables were made
P_GRID, Q_GRID = (0.1, 0.3, 0.5), (0.1, 0.5, 0.9)
DOMAINS = {  # problem config, simulations, batch, instances
    "tracking": (dict(domain="tracking", objective="griewank", dim=3, horizon=5), 300, BATCH, 10),
    "fetching": (dict(domain="fetching", spec="configs/problems/fetch_corridor.toml"), 300, 8, 5),
    "packing": (dict(domain="packing", layout="tight", num_big=1, num_small=5, per_node=3), 300, 8, 5),
}
DELTAS_PI, P_QUESTION = (0.0, 0.05, 0.1, 0.2), (0.1, 0.3, 0.5, 0.9)
DELTAS_Q, Q_QUESTION = (0.0, 0.1, 0.3), (0.1, 0.5, 0.9)
TRAP = dict(trap=150.0, threshold=-50.0)  # question 2: ρ about where 300 simulations get, feasibility loose
QUESTION_SEEDS = 10  # the first evaluation seed of the questions


class NoisyOptimum:
    """π with error δ: the known optimum u*(s) plus N(0, δ²) per dimension on the unit cube."""

    def __init__(self, problem, delta: float):
        self.problem, self.delta = problem, float(delta)

    def propose(self, key, states, depth):
        u = np.asarray(self.problem.optimum_unit(np.asarray(states.last, np.float64)))
        noise = np.asarray(jax.random.normal(key, u.shape)) * self.delta
        return np.clip(u + noise, 0.0, 1.0)


class NoisyQ:
    """Q* with error δ: Q*(s, κ) + δ · best reward · sin(a deterministic hash of (s, depth, κ))."""

    def __init__(self, problem, delta: float):
        self.problem, self.delta = problem, float(delta)

    def value(self, states, depth, unit):
        box = self.problem.space(0)
        kappa = box.lo + np.asarray(unit)[:, : self.problem.dim] * (box.hi - box.lo)
        q = self.problem.q_star(states, depth, kappa)
        h = np.sin(37.1 * np.asarray(unit).sum(-1) + 11.3 * np.asarray(states.last).sum(-1) + 3.7 * np.asarray(depth))
        return q + self.delta * self.problem.best_reward * h


def _row(part: str, label: str, instance: int, res, problem, extra: dict) -> dict:
    row = {
        "part": part,
        "method": label,
        "instance": instance,
        "budget": len(res.history),
        "best_return": res.best_return,
        "first_goal": res.first_goal,
        "wall_s": res.wall_s,
        "compile_s": res.compile_s,
        **extra,
    }
    if res.first_goal is not None:
        row["first_goal_s"] = float(res.wall_s * res.first_goal / len(res.history))
    history = np.where(np.isfinite(res.history), res.history, np.nan)
    if hasattr(problem, "optimal_return"):
        optimal = problem.optimal_return
        history = optimal - np.where(np.isfinite(res.history), res.history, -problem.horizon * 2.0)
        row["regret"] = float(history[-1])
    row["curve_at"], row["history"] = curve(history)
    return row


def heldout_run(domain: str, label: str, instance: int, ckpt_dir: str, p: float, q: float) -> dict:

    from experiments.problems import problem_config
    from gtamp_jax import voot
    from gtamp_jax.learning import QPrior, Sampler

    problem_cfg, budget, batch, _ = DOMAINS[domain]
    problem = problem_config(**problem_cfg).with_instance(instance).make()
    guide = Sampler(problem, f"{ckpt_dir}/{domain}/sampler.npz") if p < 1.0 else None
    prior = QPrior(problem, f"{ckpt_dir}/{domain}/q.npz") if q < 1.0 else None
    res = voot.search(
        problem, budget, seed=instance, batch=batch, omega=OMEGA, guide=guide, prior=prior, p=p, q_blend=q
    )
    return _row("heldout", label, instance, res, problem, {"domain": domain, "p": p, "q": q})


def question_run(kind: str, delta: float, weight: float, seed: int, budget: int) -> dict:
    from envs.tracking import Tracking
    from gtamp_jax import voot

    problem = Tracking("griewank", 3, 5, instance=2000 + seed, **(TRAP if kind == "q" else {}))
    if kind == "policy":
        guide = NoisyOptimum(problem, delta) if weight < 1.0 else None
        res = voot.search(problem, budget, seed=seed, batch=BATCH, omega=OMEGA, guide=guide, p=weight)
        label = f"δ={delta:g}, p={weight:g}"
    else:
        prior = NoisyQ(problem, delta) if weight < 1.0 else None
        res = voot.search(problem, budget, seed=seed, batch=BATCH, omega=OMEGA, prior=prior, q_blend=weight)
        label = f"δ={delta:g}, q={weight:g}"
    return _row(
        kind, label, seed, res, problem, {"delta": delta, "weight": weight, "optimal_return": problem.optimal_return}
    )


def rate(rows: list[dict]) -> float:
    """Slope of log mean regret vs log simulations over the second half of the budget."""
    at = np.asarray(rows[0]["curve_at"], np.float64)
    mean = np.mean([r["history"] for r in rows], 0)
    keep = (at >= at[-1] / 2) & (mean > 0)
    if keep.sum() < 3:
        return float("nan")
    return float(np.polyfit(np.log(at[keep]), np.log(mean[keep]), 1)[0])


def _optimal(asked: list[dict], part: str) -> str:
    values = {r["optimal_return"] for r in asked if r["part"] == part and "optimal_return" in r}
    return f"{values.pop():.2f}" if len(values) == 1 else "–"


def summarise(held: list[dict], asked: list[dict], command: str) -> str:
    out = [
        f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}. "
        'VOO proposals; mean ± 95% CI over instances. "first plan": simulations (and search seconds) to the '
        "first complete plan, over the runs that found one (their count in brackets). Tracking: "
        f"`envs/tracking.py`, Griewank-3, horizon 5 (optimal return 500), batch {BATCH}; question 2 adds a trap of "
        f"radius {TRAP['trap']:g} with feasibility at f ≥ {TRAP['threshold']:g} (optimal return "
        f"{_optimal(asked, 'q')}): there a perfect Q ranks siblings differently from their rewards; fetching: "
        "fetch_corridor with moved obstacles; packing: 1 + 5 boxes of drawn sizes, 3 to a node; both batch 8."
    ]
    for domain in dict.fromkeys(r["domain"] for r in held):
        mine_d = [r for r in held if r["domain"] == domain]
        out += [
            "",
            f"### Learned π_θ and Q_α on held-out {domain} instances ({mine_d[0]['budget']} simulations)",
            "",
            "| method | p | q | runs | first plan: simulations (found) | first plan: s | return at budget | wall s / "
            "run |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for label in dict.fromkeys(r["method"] for r in mine_d):
            mine = [r for r in mine_d if r["method"] == label]
            found = [r for r in mine if r["first_goal"] is not None]
            first = (
                f"{np.mean([r['first_goal'] for r in found]):.0f} ({len(found)}/{len(mine)})"
                if found
                else f"– (0/{len(mine)})"
            )
            secs = f"{np.mean([r['first_goal_s'] for r in found]):.2f}" if found else "–"
            out.append(
                f"| {label} | {mine[0]['p']:g} | {mine[0]['q']:g} | {len(mine)} | {first} | {secs} "
                f"| {results.cell([r['best_return'] for r in mine])} | {np.mean([r['wall_s'] for r in mine]):.1f} |"
            )
    for kind, weight in (("policy", "p"), ("q", "q")):
        out += [
            "",
            f"### Question {1 if kind == 'policy' else 2}: {'a policy' if kind == 'policy' else 'a Q'} with error δ, "
            f"mixed at {weight}",
            "",
            f"| δ | {weight} | runs | regret at budget | empirical rate (slope of log regret) |",
            "|---|---|---|---|---|",
        ]
        for label in dict.fromkeys(r["method"] for r in asked if r["part"] == kind):
            mine = [r for r in asked if r["part"] == kind and r["method"] == label]
            delta = "– (no guide)" if mine[0]["weight"] == 1.0 else f"{mine[0]['delta']:g}"
            out.append(
                f"| {delta} | {mine[0]['weight']:g} | {len(mine)} | {results.cell([r['regret'] for r in mine])} "
                f"| {rate(mine):.2f} |"
            )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoints", default="results/learning")
    parser.add_argument("--domains", nargs="*", default=list(DOMAINS), choices=list(DOMAINS))
    parser.add_argument("--seeds", type=int, default=10, help="question seeds")
    parser.add_argument("--parts", nargs="*", default=["heldout", "questions"], choices=["heldout", "questions"])
    parser.add_argument("--budget", type=int, default=300, help="simulations per question run")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/learning")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    for domain in args.domains if "heldout" in args.parts else []:
        for name in ("sampler.npz", "q.npz"):
            if not (Path(args.checkpoints) / domain / name).is_file():
                parser.error(
                    f"no {domain}/{name} in {args.checkpoints}: run `gtamp train configs/learning/{domain}.toml` first"
                )
    out = Path(args.out)
    held, done = bench.resumable(
        out / "heldout.jsonl",
        lambda r: (r["domain"], r["method"], r["instance"]),
        args.resume or "heldout" not in args.parts,
    )
    jobs, orders = [], {}
    for domain in args.domains:
        instances = DOMAINS[domain][-1]
        methods = (
            [("none", 1.0, 1.0)] + [(f"π p={p:g}", p, 1.0) for p in P_GRID] + [(f"Q q={q:g}", 1.0, q) for q in Q_GRID]
        )
        methods += [(f"π+Q p={p:g} q={q:g}", p, q) for p in P_GRID for q in Q_GRID]
        orders[domain] = {m[0]: i for i, m in enumerate(methods)}
        jobs += [
            (domain, label, 1001 + i, args.checkpoints, p, q)
            for label, p, q in methods
            for i in range(instances)
            if (domain, label, 1001 + i) not in done and "heldout" in args.parts
        ]
    bench.run_all(
        heldout_run,
        jobs,
        args.jobs,
        held,
        lambda r: (
            f"{r['domain']} {r['method']} #{r['instance']}: {r['best_return']:.2f} (first plan {r['first_goal']})"
        ),
    )
    asked, done = bench.resumable(
        out / "questions.jsonl",
        lambda r: (r["part"], r["method"], r["instance"]),
        args.resume or "questions" not in args.parts,
    )
    grid = {
        "policy": [(0.0, 1.0)] + [(d, p) for d in DELTAS_PI for p in P_QUESTION],  # (0, 1): VOO alone
        "q": [(0.0, 1.0)] + [(d, q) for d in DELTAS_Q for q in Q_QUESTION],
    }  # (0, 1): Monte-Carlo values alone
    seeds = range(QUESTION_SEEDS, QUESTION_SEEDS + args.seeds) if "questions" in args.parts else []
    jobs = [(kind, d, w, s, args.budget) for kind, pairs in grid.items() for d, w in pairs for s in seeds]
    labels = {
        (kind, d, w): f"δ={d:g}, {'p' if kind == 'policy' else 'q'}={w:g}"
        for kind, pairs in grid.items()
        for d, w in pairs
    }
    jobs = [j for j in jobs if (j[0], labels[j[:3]], j[3]) not in done]
    bench.run_all(
        question_run, jobs, args.jobs, asked, lambda r: f"{r['part']} {r['method']} #{r['instance']}: {r['regret']:.1f}"
    )
    domains = list(DOMAINS)
    held_rows = sorted(
        (r for r in held.rows if r["domain"] in orders),
        key=lambda r: (domains.index(r["domain"]), orders[r["domain"]][r["method"]], r["instance"]),
    )
    asked_rows = sorted(
        asked.rows, key=lambda r: (r["part"], r["weight"] < 1.0, r["delta"], r["weight"], r["instance"])
    )
    for domain in orders:
        shown = [
            r
            for r in held_rows
            if r["domain"] == domain and r["method"] in ("none", "π p=0.3", "Q q=0.5", "π+Q p=0.3 q=0.5")
        ]
        plots.best_so_far(
            shown,
            out / f"heldout_{domain}.png",
            f"learned guides, held-out {domain} instances",
            "simulations",
            "regret" if domain == "tracking" else "best return so far",
        )
    for kind in ("policy", "q"):
        plots.best_so_far(
            [r for r in asked_rows if r["part"] == kind],
            out / f"question_{kind}.png",
            f"{'policy' if kind == 'policy' else 'Q'} with error δ",
            "simulations",
            "regret",
        )
    command = (
        f"python -m experiments.bench_learning --checkpoints {args.checkpoints} --domains {' '.join(args.domains)} "
        f"--seeds {args.seeds} --budget {args.budget} --jobs {args.jobs}"
    )
    if "heldout" not in args.parts:
        command += f" --parts {' '.join(args.parts)} (heldout rows kept from an earlier run)"
    write_section(Path(args.results), "learning", summarise(held_rows, asked_rows, command))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
