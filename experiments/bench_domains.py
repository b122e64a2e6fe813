"""Robot-domain benchmark: the reference's packing and fetching, searched as the paper ran them.

    python -m experiments.bench_domains --stage tune|eval|batched [--domains packing fetching ...]
        [--methods voot pw-uct ...] [--seeds 20] [--tune-seeds 3] [--jobs 2] [--resume]
        [--packing-budget 3000] [--fetching-budget 2000] [--batched-scale 3]

`tune` runs every setting of each method's grid on the tuning seeds (100, 101, …); `eval` runs each
method at the setting with the best mean return on those seeds, on the evaluation seeds 0 … seeds − 1
(the two never overlap), and the project's own VOOT beside them (`voot (ours)`: the library's defaults;
`voot (ours) + n_back`: the same with a stalled root switch undone after 50 simulations, the `n_back`
chosen on packing's tuning seeds in `benchmarks/packing-best/`), and, when named, a tuned method with the
same lever at its chosen setting (`pw-uct + n_back`, `voot-sw + n_back`, `voot-decay + n_back`), so
that a tree with `n_back` is compared with baselines that have it too; `batched` runs each method named at its
chosen setting (`voot (ours)` at the library's defaults) with K = 1, 8 and 32 simulations per iteration
for `--batched-scale` times the budget, so that each batch can be read at the same seed's K = 1 run's
seconds (equal wall time) as well as at equal simulations, with the K = 1 run made beside it (the
evaluation run where the stage has none). Every (stage, domain, method, setting, seed) is one run in its
own worker process, its row appended to `OUT/runs.jsonl` at once with the commit, the date and the full
resolved options; `--resume` re-runs only what is missing, keyed by everything that changes a run. Writes
the `domains` section of `benchmarks/RESULTS.md` (the chosen settings and the tuning table; best return,
boxes placed or obstacles left, success, simulations to the first goal, seconds per run; the count and
the best return after 50, 100, 300 and 1000 simulations and at the budget) and curves with
95% bands of best return and of boxes placed / obstacles left against simulations, per domain.

The paper's settings for every method: one simulation at a time, its discount, UCB weight c = 0
(PW-UCT's c is tuned), max backup, w = 5·0.99^depth re-evaluations before a new κ (the reference's tree
has a pick node between 3-box nodes, so a packing node is two of its depths: discount and decay 0.99²),
root switching after 10 feasible κ, up to 50 screened candidates per new κ. `voot-sw` is VOO's
proposals in PW-UCT's tree (seed widening |A| ≤ 0.3·N, its c and VOO's ω tuned), so that the VOO and
uniform proposers are compared with the tree rule held equal; `voot-decay` and `voot-paper-decay` are
`voot-sw` and the paper's VOOT with VOO's ω falling from 1 over a node's first κ (`omega_decay`), so
that a node's κ spread before it exploits. `voot-paper-decay + π` and `uniform + π` (named with
`--methods`; the first on fetching only) add the learned sampler (`docs/learning.md`) to the paper's tree: each
screened candidate is the learned sampler's with probability 1 − p (p tuned), trained by `gtamp train
configs/learning/fetching_house.toml` on the house with its obstacles moved (instances 1–56, never the
benchmark's instance 0); `voot-paper-decay + Q` and `uniform + Q` instead start each new κ's value at the
learned Q of the same training run, blended with the Monte-Carlo value at weight q (tuned).
`voot + π` and `pw-uct + π` (named with `--methods`, packing only) are the paper's VOOT and PW-UCT at
their packing choices with the sampler trained by `gtamp train configs/learning/packing_reference.toml`
(instances 200–247, never an evaluation or tuning seed), which `uniform + π` uses on packing.
`METHOD, n_switch 5` (named with `--methods`; PW-UCT, RandDOOT, uniform and voot-paper-decay) is a method
at its chosen setting with the root switch after 5 feasible κ instead of 10, to read how much the switch
paces the first goal. `voot + look-ahead` and `pw-uct + look-ahead` (named with `--methods`, packing only)
are the paper's VOOT and PW-UCT at their chosen settings on the instance whose nodes look ahead (a
node's placements feasible only if the next box can still be placed, `envs.packing`). `METHOD + roll-outs`
(named with `--methods`; VOOT, PW-UCT, RandDOOT and uniform) is a method at its chosen setting
with each fresh node valued by a roll-out to the horizon: screened uniform κ as the tree's, on
the problem with estimated motions (`Expansion.rollout_motion`), so that it plans no motion.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shlex
from pathlib import Path

import jax
import numpy as np

from experiments import bench, plots, results
from experiments.bench_blackbox import write_section
from experiments.planning import _domain_counts, cost, count_curve, count_plots, curve, depth_profile
from experiments.problems import problem_config

HOUSE = "configs/problems/fetch_house.toml"
DOMAINS = {
    "packing": (problem_config(domain="packing", discount=0.99**2), 0.99**2),
    "fetching": (problem_config(domain="fetching", spec=HOUSE, forbidden=["east"], discount=0.9), 0.99),
    "packing-tight": (problem_config(domain="packing", layout="tight", discount=0.99**2), 0.99**2),
    "fetching-corridor": (
        problem_config(domain="fetching", spec="configs/problems/fetch_corridor.toml", discount=0.9),
        0.99,
    ),
}
PAPER = {
    "batch": 1,
    "c": 0.0,
    "backup": "max",
    "widening": "reevaluate",
    "w": 5.0,
    "n_switch": 10,
    "attempts": 50,
    "graft": False,
    "widen_last": False,
}
GRIDS = {  # the paper's methods and the settings tuned for each
    "voot": [{"proposer": "voo", "omega": w} for w in (0.1, 0.3, 0.5)]
    + [{"proposer": "voo", "omega": w, "first_level": 0} for w in (0.1, 0.3, 0.5)],
    "pw-uct": [
        {"proposer": "uniform", "widening": "seed", "alpha": 1.0, "delta": d, "c": c}
        for d in (0.1, 0.3)
        for c in (0.1, 1.0)
    ],
    "randdoot": [{"proposer": "randdoo", "lam": lam} for lam in (0.1, 0.5)],
    "uniform": [{"proposer": "uniform"}],
    "voot-sw": [  # VOO's proposals in PW-UCT's tree: the proposer compared with the tree rule held equal
        {"proposer": "voo", "omega": w, "widening": "seed", "alpha": 1.0, "delta": 0.3, "c": c}
        for w in (0.3, 0.5)
        for c in (0.1, 1.0)
    ],
    "voot-paper-decay": [  # the paper's VOOT with ω falling from 1 over a node's first κ
        {"proposer": "voo", "omega": w, "omega_decay": n} for w in (0.3, 0.5) for n in (10, 30)
    ],
    "voot-decay": [  # voot-sw with ω falling from 1 over a node's first κ: spread before exploitation
        {"proposer": "voo", "omega": w, "omega_decay": n, "widening": "seed", "alpha": 1.0, "delta": 0.3, "c": 1.0}
        for w in (0.3, 0.5)
        for n in (10, 30)
    ],
}
GUIDED = {  # the learned sampler proposing a share 1 − p of the candidates, at a method's chosen setting
    "voot-paper-decay + π": {"proposer": "voo", "omega": 0.5, "omega_decay": 30},  # voot-paper-decay's on fetching
    "uniform + π": {"proposer": "uniform"},  # the same guide in the same tree with uniform proposals: the baseline
    "voot + π": {"proposer": "voo", "omega": 0.5, "first_level": 0},  # voot's choice on packing
    "pw-uct + π": {"proposer": "uniform", "widening": "seed", "alpha": 1.0, "delta": 0.3, "c": 1.0},  # pw-uct's
}
GRIDS |= {m: [{**base, "p": p} for p in (0.3, 0.5, 0.7)] for m, base in GUIDED.items()}
SAMPLERS = {  # the domains with a learned sampler, each from `gtamp train` on instances the benchmark never runs
    "fetching": "benchmarks/domains/learned/fetching_house_sampler.npz",  # configs/learning/fetching_house.toml
    "packing": "benchmarks/domains/learned/packing_reference_sampler.npz",  # configs/learning/packing_reference.toml
}
PRIORED = {  # the learned Q starting each new κ's value, blended with the Monte-Carlo value at weight q
    "voot-paper-decay + Q": GUIDED["voot-paper-decay + π"],
    "uniform + Q": GUIDED["uniform + π"],
}
GRIDS |= {m: [{**base, "q_blend": q} for q in (0.1, 0.5, 0.9)] for m, base in PRIORED.items()}
Q_MODELS = {  # the domains with a learned Q, from the same training run as their sampler
    "fetching": "benchmarks/domains/learned/fetching_house_q.npz",
}
DEFAULT_METHODS = [m for m in GRIDS if m not in GUIDED and m not in PRIORED]
COUNTED = {"packing": "objects_placed", "packing-tight": "objects_placed"}  # the rest count obstacles left
N_BACK = 50  # simulations a root switch may go without a better return before it is undone (packing-best's tuning)
BACKED = {  # a tuned method at its chosen setting with stalled root switches undone: every tree given the lever
    f"{m} + n_back": m for m in ("pw-uct", "voot-sw", "voot-decay")
}
SWITCH = 5  # a root switch after this many feasible κ instead of the paper's 10: how much the switch paces a run
SWITCHED = {  # a tuned method at its chosen setting with a quicker root switch: every tree given the same one
    f"{m}, n_switch {SWITCH}": m for m in ("pw-uct", "randdoot", "uniform", "voot-paper-decay")
}
LOOKED = {  # a tuned method at its chosen setting on the packing instance whose nodes look ahead
    f"{m} + look-ahead": m for m in ("voot", "pw-uct")
}
ROLLOUT = 30  # roll-out steps: to the end of both domains' skeletons (packing 7 nodes, fetching 27 operators)
ROLLED = {  # a tuned method at its chosen setting with fresh nodes valued by roll-outs on estimated motions
    f"{m} + roll-outs": m for m in ("voot", "pw-uct", "randdoot", "uniform")
}
ONLY_ON = {  # methods whose setting, or instance, is one domain's
    **{m: "packing" for m in LOOKED},
    "voot + π": "packing",
    "pw-uct + π": "packing",
    **{m: "fetching" for m in ("voot-paper-decay + π", "voot-paper-decay + Q")},
}
OURS = "voot (ours)"
OWN = {  # the library's VOOT with the reference's screening and root switching, and with a stalled switch undone
    OURS: {},
    "voot (ours) + n_back": {"n_back": N_BACK},
}
TUNE_SEED = 100


def options(domain: str, method: str, setting: dict, batch: int = 1) -> dict:
    """The resolved search options of a run: the paper's (or the library's defaults, for ours) and the setting."""
    decay = DOMAINS[domain][1]
    if method in BACKED:
        return {**options(domain, BACKED[method], setting, batch), "n_back": N_BACK}
    if method in SWITCHED:
        return {**options(domain, SWITCHED[method], setting, batch), "n_switch": SWITCH}
    if method in LOOKED:
        return options(domain, LOOKED[method], setting, batch)
    if method in ROLLED:
        return {**options(domain, ROLLED[method], setting, batch), "rollout": ROLLOUT, "rollout_motion": "estimated"}
    if method in OWN:
        return {"batch": batch, "attempts": PAPER["attempts"], "n_switch": PAPER["n_switch"], **OWN[method], **setting}
    opts = {**PAPER, "batch": batch, "decay": decay, **setting}
    if method in GUIDED:
        opts["sampler"] = SAMPLERS[domain]
    if method in PRIORED:
        opts["q_model"] = Q_MODELS[domain]
    if opts.get("proposer") == "voo":  # the reference's VOO never forgets a node's κ
        opts = {"restart": 0, **opts}
    if opts["widening"] == "seed":  # PW-UCT widens by its own rule
        opts = {k: v for k, v in opts.items() if k not in ("w", "decay")}
    return opts


def problem_for(domain: str, seed: int, lookahead: bool = False):
    """A packing instance is drawn per seed (the reference sets the seed before building the problem); the
    fetching house is fixed. `lookahead`: a packing node's placements look ahead (`envs.packing`)."""
    cfg = DOMAINS[domain][0]
    instance = seed if cfg.domain == "packing" and cfg.layout == "reference" else 0
    cfg = cfg.with_instance(instance)
    return (dataclasses.replace(cfg, lookahead=True) if lookahead else cfg).make()


def one_run(stage: str, domain: str, method: str, setting: dict, seed: int, budget: int, batch: int = 1) -> dict:
    from gtamp_jax import voot

    opts = options(domain, method, setting, batch)
    problem = problem_for(domain, seed, lookahead=method in LOOKED)
    res = voot.search(problem, budget, seed=seed, **opts)
    at, hist = curve(res.history)
    seconds = res.seconds if res.seconds is not None else np.zeros(len(res.history))
    return {
        "stage": stage,
        "domain": domain,
        "method": method,
        "setting": setting,
        "options": opts,
        "seed": seed,
        "budget": budget,
        "batch": batch,
        "best_return": res.best_return,
        "status": res.status,
        "plan_length": len(res.best_plan),
        "best_plan": [k.tolist() for k in res.best_plan],
        "first_goal": res.first_goal,
        **_domain_counts(problem, res.best_plan),
        **count_curve(problem, res, at),
        "curve_at": at,
        "history": hist,
        "seconds": seconds[np.asarray(at) - 1].tolist(),
        **cost(res),
        **depth_profile(res),
        "num_screened": res.num_screened,
        **results.provenance(),
        "versions": results.versions(),
    }


def key(row: dict) -> tuple:
    return (
        row["stage"],
        row["domain"],
        row["method"],
        json.dumps(row["options"], sort_keys=True),
        row["seed"],
        row["budget"],
    )


def chosen(rows: list[dict], domain: str, method: str) -> dict:
    """The setting of `method` with the best mean return over the tuning seeds of `domain` that every
    tuned setting ran (the first of the grid when nothing was tuned)."""
    tuned = [r for r in rows if r["stage"] == "tune" and r["domain"] == domain and r["method"] == method]
    by_setting = {
        json.dumps(s, sort_keys=True): {r["seed"]: r["best_return"] for r in tuned if r["setting"] == s}
        for s in GRIDS[method]
    }
    by_setting = {s: seeds for s, seeds in by_setting.items() if seeds}
    if not by_setting:
        return GRIDS[method][0]
    shared = set.intersection(*(set(seeds) for seeds in by_setting.values()))
    scores = {s: np.mean([seeds[i] for i in shared]) if shared else -np.inf for s, seeds in by_setting.items()}
    return json.loads(max(scores, key=scores.__getitem__))


def tuned_as(method: str) -> str:
    """The method whose tuning rows choose `method`'s setting: itself, or the one it adds `n_back`, the
    look-ahead, roll-outs or a quicker root switch to."""
    return BACKED.get(method) or LOOKED.get(method) or ROLLED.get(method) or SWITCHED.get(method, method)


def evaluated(rows: list[dict], earlier: bool = True) -> list[dict]:
    """The evaluation rows, a method's at its chosen setting under its own name; rows of a setting chosen
    before the tuning grid grew are kept beside them as "METHOD, earlier choice {…}" (`earlier`), so
    that a lever's effect shows on the same evaluation seeds."""
    ev = [r for r in rows if r["stage"] == "eval"]
    choice = {(d, m): chosen(rows, d, tuned_as(m)) for d, m in {(r["domain"], r["method"]) for r in ev} if m not in OWN}
    out = []
    for r in ev:
        if r["method"] in OWN or r["setting"] == choice[r["domain"], r["method"]]:
            out.append(r)
        elif earlier:
            out.append({**r, "method": f"{r['method']}, earlier choice {json.dumps(r['setting'])}"})
    return out


def _methods(rows: list[dict], domain: str) -> list[str]:
    """The method labels of `domain`'s rows: the paper's methods, those given `n_back`, ours, then earlier choices."""
    names = list(dict.fromkeys(r["method"] for r in rows if r["domain"] == domain))
    order = [*GRIDS, *BACKED, *LOOKED, *ROLLED, *SWITCHED, *OWN]
    return sorted(names, key=lambda m: (order.index(m) if m in order else len(order), m))


def summarise(rows: list[dict], command: str) -> str:
    out = [
        f"Commands: {command}. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}. "
        "Rows from commits "
        + ", ".join(sorted({r["commit"] for r in rows}))
        + " on "
        + ", ".join(sorted({r["date"] for r in rows}))
        + ". Tuning seeds start at 100, evaluation seeds at 0; "
        "mean ± 95% CI over the evaluation seeds.",
        "",
        "Settings chosen on the tuning seeds (mean best return per setting over the seeds it ran; the choice "
        "compares settings on the seeds all of them ran):",
        "",
        "| domain | method | setting | tuning seeds | mean best return |",
        "|---|---|---|---|---|",
    ]
    for domain in DOMAINS:
        for method in GRIDS:
            pick = chosen(rows, domain, method)
            for setting in GRIDS[method]:
                mine = [
                    r
                    for r in rows
                    if r["stage"] == "tune"
                    and r["domain"] == domain
                    and r["method"] == method
                    and r["setting"] == setting
                ]
                if mine:
                    mark = " (chosen)" if setting == pick else ""
                    out.append(
                        f"| {domain} | {method} | {json.dumps(setting)}{mark} | {len(mine)} | "
                        f"{results.fmt(np.mean([r['best_return'] for r in mine]))} |"
                    )
    out += [
        "",
        "Success: the goal reached (every box placed, the volume clear); for packing also the reference's own "
        "success count, fewer than 10 of 20 boxes left.",
        "",
        "| domain | method | seeds | best return | success | placed / remaining | first goal (simulations) "
        "| new κ per simulation | seconds per run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    ev = evaluated(rows)
    for domain in DOMAINS:
        for method in _methods(ev, domain):
            mine = [r for r in ev if r["domain"] == domain and r["method"] == method]
            count = COUNTED.get(domain, "obstacles_remaining")
            goals = [r["first_goal"] for r in mine if r["first_goal"] is not None]
            first = f"{results.cell(goals)} ({len(goals)} runs)" if goals else "–"
            success = f"{np.mean([r['status'] == 'goal' for r in mine]):.0%}"
            if count == "objects_placed":
                success += f" ({np.mean([r[count] > 10 for r in mine]):.0%} < 10 left)"
            out.append(
                f"| {domain} ({mine[0]['budget']} sims) | {method} | {len(mine)} | "
                f"{results.cell([r['best_return'] for r in mine])} "
                f"| {success} | {results.cell([r[count] for r in mine])} "
                f"| {first} | {np.mean([r['fresh_share'] for r in mine]):.0%} | "
                f"{np.mean([r['wall_s'] for r in mine]):.1f} |"
            )
    out += paired_first_goal(ev)
    out += budget_table(ev)
    out += depth_table(ev)
    batched = [r for r in rows if r["stage"] == "batched"]
    if batched:
        out += [
            "",
            "Batched: K simulations per iteration at the method's chosen setting, read at the seconds of the "
            "same seed's K = 1 run (equal wall time: search seconds; end to end: the search's compiles counted "
            "first on both sides; a run that spent its budget sooner, at its end) and at its simulations; "
            "K = 1 is the stage's own run of that seed, made beside the batches (the evaluation run where the "
            "stage has none).",
            "",
            "| domain | method | K | seeds | best return, equal wall time | end to end | best return, equal "
            "simulations | simulations in that time | goal by then | placed / remaining by then | evaluations/s |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        ev = evaluated(rows, earlier=False)
        for domain, method in sorted({(r["domain"], r["method"]) for r in batched}):
            base = {r["seed"]: r for r in ev if r["domain"] == domain and r["method"] == method}
            base |= {
                r["seed"]: r
                for r in batched
                if r["domain"] == domain
                and r["method"] == method
                and r["batch"] == 1
                and r["seed"] in base
                and r["setting"] == base[r["seed"]]["setting"]
            }
            count = COUNTED.get(domain, "obstacles_remaining")
            seeds = sorted({r["seed"] for r in batched if r["domain"] == domain and r["method"] == method})
            mine = [base[s] for s in seeds if s in base]
            if mine:  # the K = 1 runs of the same seeds, read at their own end
                best = results.cell([r["best_return"] for r in mine])
                out.append(
                    f"| {domain} | {method} | 1 | {len(mine)} | {best} | {best} | {best} "
                    f"| {np.mean([r['num_simulations'] for r in mine]):.0f} "
                    f"| {np.mean([r['status'] == 'goal' for r in mine]):.0%} "
                    f"| {results.cell([r[count] for r in mine])} "
                    f"| {np.mean([r['evaluations_per_s'] for r in mine]):.0f} |"
                )
            for k in sorted({r["batch"] for r in batched if r["domain"] == domain and r["method"] == method} - {1}):
                mine = [
                    r
                    for r in batched
                    if r["domain"] == domain
                    and r["method"] == method
                    and r["batch"] == k
                    and r["seed"] in base
                    and r["setting"] == base[r["seed"]]["setting"]
                ]
                if not mine:
                    continue
                read = [read_at(r, base[r["seed"]], count) for r in mine]
                wall, sims, reached, goals, counts = zip(*read, strict=True)
                whole = [end_to_end(r, base[r["seed"]]) for r in mine]
                out.append(
                    f"| {domain} | {method} | {k} | {len(mine)} | {results.cell(wall)} | {results.cell(whole)} "
                    f"| {results.cell(sims)} "
                    f"| {np.mean(reached):.0f} | {np.mean(goals):.0%} | {results.cell(counts)} "
                    f"| {np.mean([r['evaluations_per_s'] for r in mine]):.0f} |"
                )
    return "\n".join(out)


def _index(run: dict, simulations: int) -> int:
    """The point of `run`'s curves (`history`, `curve_at`, the count curves) after `simulations`."""
    return int(np.searchsorted(run["curve_at"], simulations).clip(0, len(run["history"]) - 1))


def read_at(run: dict, k1: dict, count: str) -> tuple[float, float, int, bool, int]:
    """A batched run read against the same seed's K = 1 run: its best return at K = 1's seconds and at
    K = 1's simulations, the simulations it had done by those seconds, whether it had reached a goal
    by then, and `count` (boxes placed or obstacles left) of its best plan then."""
    t = np.asarray(run["seconds"])
    i = max(int(np.sum(t <= k1["wall_s"])) - 1, 0)
    j = _index(run, k1["num_simulations"])
    at = run["curve_at"][i]
    goal = run["first_goal"] is not None and run["first_goal"] <= at
    return bench.at_seconds(run, k1["wall_s"]), float(run["history"][j]), at, goal, run[f"{count}_curve"][i]


def end_to_end(run: dict, k1: dict) -> float:
    """`run`'s best return at the seconds K = 1's run took end to end, both runs' compiles counted first."""
    shifted = {**run, "seconds": list(np.asarray(run["seconds"]) + run["compile_s"])}
    return bench.at_seconds(shifted, k1["wall_s"] + k1["compile_s"])


BASELINES = (
    "pw-uct",
    "randdoot",
    "uniform",
    "pw-uct + n_back",
    "pw-uct + look-ahead",
    *(f"{m} + roll-outs" for m in ("pw-uct", "randdoot", "uniform")),
    "uniform + π",
    "pw-uct + π",
    "uniform + Q",
    *(f"{m}, n_switch {SWITCH}" for m in ("pw-uct", "randdoot", "uniform")),
)


def _goal(row: dict) -> int:
    """Simulations to the run's first goal, its budget where it reached none."""
    return row["first_goal"] if row["first_goal"] is not None else row["budget"]


def paired_first_goal(rows: list[dict]) -> list[str]:
    """Each VOO method's (ours included) simulations to its first goal against each baseline's on the same
    seeds — a method with the quicker root switch against the baselines with it, the rest against those
    without: the per-seed difference (a run that reached no goal counts at its budget), so that a gap is
    read against the seeds' own spread rather than two means."""
    out = [
        "",
        "First goal, paired by seed: the VOO method's simulations to its first goal minus the baseline's on "
        "the same evaluation seed (a run without a goal counts at its budget); mean ± 95% CI, and the seeds "
        "where it came earlier / later.",
        "",
        "| domain | method | against | seeds | difference (simulations) | earlier / later |",
        "|---|---|---|---|---|---|",
    ]
    rows_before = len(out)
    for domain in DOMAINS:
        by: dict[str, dict[int, dict]] = {}
        for r in rows:
            if r["domain"] == domain:
                by.setdefault(r["method"], {})[r["seed"]] = r
        for method in (
            m
            for m in _methods(rows, domain)
            if m not in BASELINES and any(m in group for group in (GRIDS, BACKED, LOOKED, ROLLED, SWITCHED, OWN))
        ):
            for base in (
                b
                for b in BASELINES
                if b in by and all((b in group) == (method in group) for group in (SWITCHED, LOOKED, ROLLED))
            ):
                seeds = sorted(set(by[method]) & set(by[base]))
                if not seeds:
                    continue
                diff = np.array([_goal(by[method][s]) - _goal(by[base][s]) for s in seeds])
                out.append(
                    f"| {domain} | {method} | {base} | {len(seeds)} | {results.cell(diff)} "
                    f"| {int(np.sum(diff < 0))} / {int(np.sum(diff > 0))} |"
                )
    return out if len(out) > rows_before else []


def depth_table(rows: list[dict], depths: int = 6) -> list[str]:
    """Where each method's κ went by node depth in the evaluation runs: the mean over seeds of κ
    evaluated, their feasible share, and the spread of a node's κ (per-dimension standard deviation)."""
    have = [r for r in rows if "depth_kappa" in r]
    if not have:
        return []
    out = [
        "",
        "Where the κ went, per node depth (evaluation runs, mean over seeds): κ evaluated at that depth, their "
        "feasible share, and the spread of a node's κ (per-dimension standard deviation in κ's units).",
        "",
        "| domain | method | " + " | ".join(f"depth {d}" for d in range(depths)) + " |",
        "|---|---|" + "---|" * depths,
    ]
    for domain in DOMAINS:
        for method in _methods(have, domain):
            mine = [r for r in have if r["domain"] == domain and r["method"] == method]
            cells = []
            for d in range(depths):
                at = [r for r in mine if len(r["depth_kappa"]) > d]
                if not at:
                    cells.append("–")
                    continue
                n = np.sum([r["depth_kappa"][d] for r in at]) / len(mine)
                feasible = np.mean([r["depth_feasible"][d] for r in at])
                spread = np.mean([r["depth_spread"][d] for r in at])
                cells.append(f"{n:.0f} κ, {feasible:.0%}, {spread:.2f}")
            out.append(f"| {domain} | {method} | " + " | ".join(cells) + " |")
    return out


def budget_table(rows: list[dict], at: tuple[int, ...] = (50, 100, 300, 1000)) -> list[str]:
    """What each method's best plan reached as its budget was spent (evaluation runs, mean over seeds):
    boxes placed or obstacles left, and the best return, after `at` simulations and at the budget."""
    out = [
        "",
        "Against the budget (evaluation runs, mean over seeds): boxes placed (packing) or obstacles left "
        "(fetching) by the best plan after that many simulations, and the best return then.",
        "",
        "| domain | method | " + " | ".join(map(str, at)) + " | budget |",
        "|---|---|" + "---|" * (len(at) + 1),
    ]
    for domain in DOMAINS:
        count = COUNTED.get(domain, "obstacles_remaining")
        for method in _methods(rows, domain):
            mine = [r for r in rows if r["domain"] == domain and r["method"] == method and f"{count}_curve" in r]
            if not mine:
                continue
            cells = []
            for sims in (*at, mine[0]["budget"]):
                points = [_index(r, sims) for r in mine]
                reached = np.mean([r[f"{count}_curve"][i] for r, i in zip(mine, points, strict=True)])
                best = np.mean([r["history"][i] for r, i in zip(mine, points, strict=True)])
                cells.append(f"{reached:.4g}, {best:.4g}")
            out.append(f"| {domain} | {method} | " + " | ".join(cells) + " |")
    return out


def render(rows: list[dict], domain: str, out: Path) -> None:
    """`OUT/plan-DOMAIN.png`: the instance and the best plan of the best evaluation run, drawn top-down."""
    from experiments.render import top_down

    mine = [r for r in evaluated(rows, earlier=False) if r["domain"] == domain and "best_plan" in r]
    if not mine:
        return
    best = max(mine, key=lambda r: (r["status"] == "goal", r["best_return"]))
    problem = problem_for(domain, best["seed"])
    problem.trace = []
    steps = problem.replay([np.asarray(k, np.float32) for k in best["best_plan"]])
    top_down(
        problem,
        steps,
        out / f"plan-{domain}.png",
        title=f"{domain}: {best['method']}, seed {best['seed']}, return {best['best_return']:.2f} ({best['status']})",
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stage", choices=["tune", "eval", "batched"], required=True)
    parser.add_argument("--domains", nargs="+", choices=list(DOMAINS), default=["packing", "fetching"])
    parser.add_argument(
        "--methods",
        nargs="+",
        choices=[*GRIDS, *BACKED, *LOOKED, *ROLLED, *SWITCHED, *OWN],
        default=[*DEFAULT_METHODS, *OWN],
    )
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--tune-seeds", type=int, default=3)
    parser.add_argument("--packing-budget", type=int, default=3000)
    parser.add_argument("--fetching-budget", type=int, default=2000)
    parser.add_argument("--batched-scale", type=int, default=3, help="the batched runs' budget, in domain budgets")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/domains")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.tune_seeds < 1 or args.batched_scale < 1:
        parser.error("--seeds, --tune-seeds and --batched-scale must be >= 1")
    for learned, models, what in ((GUIDED, SAMPLERS, "sampler"), (PRIORED, Q_MODELS, "Q")):
        if missing := [f"{m} on {d}" for m in args.methods if m in learned for d in args.domains if d not in models]:
            runs_on = ", ".join(models)
            parser.error(f"{', '.join(missing)}: no learned {what} for that domain; these methods run on {runs_on}")
    if elsewhere := [f"{m} on {d}" for m in args.methods if m in ONLY_ON for d in args.domains if d != ONLY_ON[m]]:
        parser.error(f"{', '.join(elsewhere)}: that method's setting or instance is one domain's; run it on that one")
    out = Path(args.out)
    writer, done = bench.resumable(out / "runs.jsonl", key, args.resume)
    budget = {d: args.packing_budget if d.startswith("packing") else args.fetching_budget for d in DOMAINS}
    jobs = []
    for domain in args.domains:
        for method in args.methods:
            if args.stage == "tune" and method in GRIDS and len(GRIDS[method]) > 1:
                jobs += [
                    ("tune", domain, method, s, TUNE_SEED + i, budget[domain])
                    for s in GRIDS[method]
                    for i in range(args.tune_seeds)
                ]
            elif args.stage == "eval":
                setting = {} if method in OWN else chosen(writer.rows, domain, tuned_as(method))
                jobs += [("eval", domain, method, setting, seed, budget[domain]) for seed in range(args.seeds)]
            elif args.stage == "batched":
                setting = {} if method in OWN else chosen(writer.rows, domain, tuned_as(method))
                jobs += [
                    ("batched", domain, method, setting, seed, args.batched_scale * budget[domain], k)
                    for k in (1, 8, 32)
                    for seed in range(args.seeds)
                ]
    jobs = [
        j
        for j in jobs
        if key(
            {
                "stage": j[0],
                "domain": j[1],
                "method": j[2],
                "seed": j[4],
                "budget": j[5],
                "options": options(j[1], j[2], j[3], j[6] if len(j) > 6 else 1),
            }
        )
        not in done
    ]
    bench.run_all(
        one_run,
        jobs,
        args.jobs,
        writer,
        lambda r: (
            f"{r['stage']} {r['domain']} {r['method']} {r['setting']} "
            f"K={r['batch']} seed {r['seed']}: {r['best_return']:.2f} ({r['status']}) in {r['wall_s']:.1f} s"
        ),
    )
    rows = writer.rows
    for domain in DOMAINS:
        mine = [r for r in evaluated(rows, earlier=False) if r["domain"] == domain]
        if mine:
            plots.best_so_far(
                mine, out / f"{domain}.png", title=domain, xlabel="simulations", ylabel="best return so far"
            )
            count_plots(mine, out, domain, prefix=f"{domain}_")
    command = (
        f"`python -m experiments.bench_domains --stage {args.stage} --domains {' '.join(args.domains)} "
        + (f"--methods {shlex.join(args.methods)} " if args.methods != [*DEFAULT_METHODS, *OWN] else "")
        + (f"--batched-scale {args.batched_scale} " if args.stage == "batched" else "")
        + f"--seeds {args.seeds} --tune-seeds {args.tune_seeds} --jobs {args.jobs}"
        + (" --resume" if args.resume else "")
        + "`"
    )
    for domain in DOMAINS:
        render(rows, domain, out)
    log = out / "commands.txt"
    commands = list(dict.fromkeys([*(log.read_text().splitlines() if log.exists() else []), command]))
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text("\n".join(commands) + "\n")
    write_section(Path(args.results), "domains", summarise(rows, ", ".join(commands)))
    print(f"wrote {args.results} and {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
