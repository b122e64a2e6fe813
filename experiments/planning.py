"""Planning experiments: tree-search methods × seeds on one problem, written as JSONL + PNG + a table."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Literal

import jax
import numpy as np
from tqdm import tqdm

from experiments import plots, results
from experiments.config import ConfigError
from experiments.problems import ProblemConfig
from gtamp_jax import fields, sequence_search, voot
from gtamp_jax.evaluate import evaluator


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """One planner: `label` names its rows and curves; `planner`: "voot" (options of `VOOTConfig`, on top
    of a `preset` of `voot.PRESETS` if given: "pw-uct", "voot-reference", "doot", …) or "sequence"
    (options of `SequenceConfig`); `options`: that config's fields (below)."""

    label: str
    planner: Literal["voot", "sequence"] = "voot"
    preset: str = ""
    options: dict[str, Any] = dataclasses.field(default_factory=dict)

    def validate(self, prefix: str) -> None:
        if self.preset and (self.planner != "voot" or self.preset not in voot.PRESETS):
            raise ConfigError(
                f"{prefix}.preset: {self.preset!r} is not a VOOT preset; presets are {sorted(voot.PRESETS)}"
            )
        try:
            self.config().validate()
        except (ValueError, TypeError) as err:
            raise ConfigError(f"{prefix}.options: {err}") from None

    def config(self) -> voot.VOOTConfig | sequence_search.SequenceConfig:
        if self.planner == "voot":
            return voot.preset(self.preset, **self.options) if self.preset else voot.VOOTConfig.of(**self.options)
        return sequence_search.SequenceConfig.of(**self.options)

    def search(self, problem, budget: int, seed: int) -> voot.SearchResult:
        planner = voot if self.planner == "voot" else sequence_search
        return planner.search(problem, budget, seed=seed, config=self.config())


@dataclasses.dataclass(frozen=True)
class PlanningConfig:
    """Planners on one problem: each of `methods` searches the `problem` `seeds` times for `budget`;
    `name` names the results folder `output_dir/name`; `save_trees` keeps every search tree there."""

    kind: Literal["planning"]  # which schema the file follows
    name: str
    problem: ProblemConfig
    methods: list[SearchConfig]
    budget: int = 1000  # simulations for VOOT, evaluations for sequence search
    seeds: int = 5
    first_seed: int = 0  # seeds first_seed … first_seed + seeds − 1 (tuning runs take their own, e.g. 100)
    output_dir: str = "results"
    save_trees: bool = False
    instance_per_seed: bool = False  # seed s searches problem instance s (as the reference builds packing per seed)
    compile_cache: str = ""  # compile cache: "" ($GTAMP_JAX_CACHE or ~/.cache/gtamp-jax/xla), "off" or a folder

    def validate(self, prefix: str) -> None:
        if self.instance_per_seed and not self.problem.INSTANCED:
            raise ConfigError(
                f"instance_per_seed: the {self.problem.domain} domain has no instances; only tracking, "
                "packing and fetching do"
            )
        fields.integer("", self, ("budget", "seeds"), 1)
        fields.integer("", self, ("first_seed",), 0)
        if not self.methods:
            raise ConfigError("methods: give at least one [[methods]] table")
        labels = [m.label for m in self.methods]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"methods: labels must be distinct, got {labels}")
        fields.file_name("", self, "name")

    def problem_of(self, seed: int) -> ProblemConfig:
        """The problem seed `seed` searches: its own instance with `instance_per_seed`, else the config's."""
        return self.problem.with_instance(seed) if self.instance_per_seed else self.problem


def curve(history: np.ndarray, points: int = 200) -> tuple[list[int], list[float]]:
    """The best-return curve at ≤ `points` simulation counts (1-based), for compact results files."""
    at = np.unique(np.linspace(0, len(history) - 1, points).astype(int))
    return (at + 1).tolist(), history[at].tolist()


def run(cfg: PlanningConfig, raw: dict, show_progress: bool = True) -> Path:
    """Run every method × seed, writing results as each finishes; returns the results folder."""
    out = Path(cfg.output_dir) / cfg.name
    problems = {}
    writer = results.Writer(out / "runs.jsonl")
    jobs = [(m, s) for m in cfg.methods for s in range(cfg.first_seed, cfg.first_seed + cfg.seeds)]
    for m, seed in tqdm(jobs, desc=cfg.name, unit="run", disable=not show_progress, leave=False):
        instance = getattr(cfg.problem_of(seed), "instance", 0)
        if instance not in problems:
            problems[instance] = cfg.problem_of(seed).make()
        writer.append(one_run(cfg, m, seed, raw, problems[instance], out / "trees" if cfg.save_trees else None))
    rows = writer.rows
    spec = cfg.problem.domain == "spec"
    plots.best_so_far(
        rows,
        out / "best_return.png",
        title=cfg.problem.title,
        xlabel="simulations" + (" over all subproblems" if spec else ""),
        ylabel="task objects packed" if spec else "best return so far",
    )
    counted = count_plots(rows, out, cfg.problem.title)
    print(spec_table(rows) if spec else summary_table(rows))
    print(f"results: {out / 'runs.jsonl'}")
    print("plot: " + ", ".join(str(p) for p in [out / "best_return.png", *counted]))
    return out


def count_plots(rows: list[dict], out: Path, title: str, prefix: str = "") -> list[Path]:
    """Objects placed / obstacles remaining vs simulations (95% bands), for rows that recorded them."""
    written = []
    for name in COUNTERS:
        mine = [{**r, "history": r[f"{name}_curve"]} for r in rows if f"{name}_curve" in r]
        if mine:
            path = out / f"{prefix}{name}.png"
            plots.best_so_far(
                mine, path, title=title, xlabel="simulations", ylabel=name.replace("_", " ") + " (best plan)"
            )
            written.append(path)
    return written


def one_run(
    cfg: PlanningConfig, m: SearchConfig, seed: int, raw: dict, problem=None, trees: Path | None = None
) -> dict:
    """One method × seed of `cfg` (on `problem`, made from the config when not given): its results row."""
    if problem is None:
        problem = cfg.problem_of(seed).make()
    started = time.time()
    if cfg.problem.domain == "spec":
        return _spec_row(cfg, m, seed, raw, problem, started)
    res = m.search(problem, cfg.budget, seed=seed)
    if trees is not None:
        res.save(trees / f"{m.label}-seed{seed}.npz")
    at, hist = curve(res.history)
    return {
        "config": raw,
        "seed": seed,
        "method": m.label,
        "problem": cfg.problem_of(seed).resolved(),
        "budget": cfg.budget,
        "best_return": res.best_return,
        "status": res.status,
        "plan_length": len(res.best_plan),
        "best_plan": [k.tolist() for k in res.best_plan],
        "operators": problem.describe()[: len(res.best_plan)] if hasattr(problem, "describe") else [],
        **_domain_counts(problem, res.best_plan),
        "goal_return": res.goal_return,
        "goal_plan": [k.tolist() for k in res.goal_plan],
        **count_curve(problem, res, at),
        "curve_at": at,
        "history": hist,
        **cost(res),
        "started_at": started,
        "versions": results.versions(),
        **results.provenance(),
    }


def cost(res: voot.SearchResult) -> dict:
    """What a search spent: simulations and evaluations (per second after compiling), how many
    simulations evaluated a new κ (their share over each tenth of the budget too), and its seconds."""
    fresh = res.fresh if res.fresh is not None else np.ones(res.num_simulations, bool)
    tenths = [float(part.mean()) for part in np.array_split(fresh, 10) if len(part)]
    wall = max(res.wall_s, 1e-9)
    return {
        "num_simulations": res.num_simulations,
        "num_evaluations": res.num_evaluations,
        "num_infeasible": res.num_infeasible,
        "num_grafted": res.num_grafted,
        "num_empty": res.num_empty,
        "fresh_share": float(fresh.mean()) if len(fresh) else 0.0,
        "fresh_share_tenths": tenths,
        "simulations_per_s": res.num_simulations / wall,
        "evaluations_per_s": res.num_evaluations / wall,
        "wall_s": res.wall_s,
        "compile_s": res.compile_s,
        "num_compiles": res.num_compiles,
        "num_cache_hits": res.num_cache_hits,
    }


def depth_profile(res: voot.SearchResult) -> dict:
    """Where a tree spent its κ, per node depth: κ evaluated, their feasible share, the nodes holding
    them, and the spread of a node's κ (the per-dimension standard deviation of its κ, in κ's units,
    averaged over nodes with two or more), so a reader sees at which depth runs die and how wide each
    node searched."""
    tree = res.tree
    n_e = tree.num_edges
    depth = tree.node_depth[tree.edge_node[:n_e]]
    kappa, feasible, nodes, spread = [], [], [], []
    for d in range(int(depth.max()) + 1 if n_e else 0):
        at = np.flatnonzero(depth == d)
        kappa.append(len(at))
        feasible.append(float(tree.edge_feasible[at].mean()) if len(at) else 0.0)
        owners = np.unique(tree.edge_node[at])
        nodes.append(len(owners))
        stds = [
            float(tree.edge_kappa[at[tree.edge_node[at] == o]].std(0).mean())
            for o in owners
            if np.sum(tree.edge_node[at] == o) > 1
        ]
        spread.append(float(np.mean(stds)) if stds else 0.0)
    return {"depth_kappa": kappa, "depth_feasible": feasible, "depth_nodes": nodes, "depth_spread": spread}


def _spec_row(cfg: PlanningConfig, m: SearchConfig, seed: int, raw: dict, solver, started: float) -> dict:
    """A spec solved by subproblems: the chained plan, its operations and each subproblem's statistics.
    `history` counts task objects packed against the simulations spent over all subproblems."""
    out = solver.solve(m.search, cfg.budget, seed)
    at, hist = curve(out.history) if len(out.history) else ([], [])
    return {
        "config": raw,
        "seed": seed,
        "method": m.label,
        "problem": cfg.problem.resolved(),
        "budget": cfg.budget,
        "best_return": out.best_return,
        "status": out.status,
        "failure": out.failure,
        "plan_length": out.num_operations,
        "num_operations": out.num_operations,
        "operations_bound": out.bound.operations if out.bound else None,
        "operations_gap": out.gap,
        "necessary_obstacles": list(out.bound.necessary) if out.bound else [],
        "bound_s": out.bound_s,
        "best_plan": [k.tolist() for k in out.plan],
        "operators": out.operations,
        "skeleton": [[op.kind, list(op.objects), op.region] for op in out.skeleton],
        "subproblems": out.subproblems,
        "backtracks": out.backtracks,
        "assumptions": out.assumptions,
        "objects_packed": int(out.history[-1]) if len(out.history) else 0,
        "curve_at": at,
        "history": hist,
        "num_simulations": int(len(out.history)),
        "num_evaluations": int(sum(r["evaluations"] for r in out.subproblems)),
        "num_infeasible": 0,
        "wall_s": out.wall_s,
        "compile_s": out.compile_s,
        "num_compiles": out.num_compiles,
        "total_s": out.total_s,
        "started_at": started,
        "versions": results.versions(),
        **results.provenance(),
    }


def _domain_counts(problem, plan) -> dict:
    """Objects placed (packing) or obstacles remaining (fetching) at the end of the best plan."""
    counts = {}
    if hasattr(problem, "num_placed") or hasattr(problem, "obstacles_remaining"):
        steps = problem.replay(plan)
        end = steps[-1].state if steps else jax.tree.map(lambda a: np.asarray(a)[None], problem.init_state())
        if hasattr(problem, "num_placed"):
            counts["objects_placed"] = int(problem.num_placed(end)[0])
        if hasattr(problem, "obstacles_remaining"):
            counts["obstacles_remaining"] = int(problem.obstacles_remaining(end)[0])
    return counts


COUNTERS = {"objects_placed": "num_placed", "obstacles_remaining": "obstacles_remaining"}


def count_curve(problem, res, at: list[int]) -> dict:
    """Objects placed (packing) or obstacles remaining (fetching) at the end of the best plan after
    each simulation count of `at`, as `{name}_curve`: one batched step over the distinct last edges
    of the best paths from the states before them (an infeasible last edge leaves that state)."""
    counters = {name: getattr(problem, fn) for name, fn in COUNTERS.items() if hasattr(problem, fn)}
    if not counters or getattr(res, "best_ends", None) is None or not len(at):
        return {}
    ends = res.best_ends[np.asarray(at) - 1]
    edges, inverse = np.unique(ends, return_inverse=True)
    start = jax.tree.map(lambda a: np.asarray(a)[None], problem.init_state())
    real = edges[edges >= 0]
    tree = res.tree
    if len(real):
        before = jax.tree.map(lambda a: np.asarray(a)[tree.edge_node[real]], res.states)
        step = evaluator(problem)(
            before, tree.node_depth[tree.edge_node[real]].astype(np.int32), tree.edge_kappa[real].astype(np.float32)
        )
        after = jax.tree.map(
            lambda s, a: np.concatenate([s, np.asarray(a)]) if edges[0] < 0 else np.asarray(a), start, step.state
        )
    else:
        after = start
    return {f"{name}_curve": np.asarray(count(after))[inverse].astype(int).tolist() for name, count in counters.items()}


def summary_table(rows: list[dict]) -> str:
    """Markdown table: mean ± 95% CI of the best return, plan length and speed, per method."""
    lines = [
        "| method | runs | best return (mean ± 95% CI) | plan length | simulations/s | evaluations/s "
        "| new κ per simulation | compiles (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        best = results.cell([r["best_return"] for r in mine])
        length = np.mean([r["plan_length"] for r in mine])
        wall = max(np.sum([r["wall_s"] for r in mine]), 1e-9)
        rate = np.sum([r["budget"] for r in mine]) / wall
        evals = np.sum([r["num_evaluations"] for r in mine]) / wall
        fresh = np.mean([r.get("fresh_share", 1.0) for r in mine])
        comp = f"{sum(r.get('num_compiles', 0) for r in mine)} ({np.sum([r['compile_s'] for r in mine]):.2f})"
        lines.append(
            f"| {method} | {len(mine)} | {best} | {length:.1f} | {rate:.0f} | {evals:.0f} | {fresh:.0%} | {comp} |"
        )
    return "\n".join(lines)


def bound_cells(solved: list[dict]) -> tuple[str, str]:
    """The lower bound of solved spec runs and the share of them within 2 operations of it ("–" for rows
    made before the bound was recorded)."""
    gaps = [r["operations_gap"] for r in solved if r.get("operations_gap") is not None]
    if not gaps:
        return "–", "–"
    bounds = sorted({r["operations_bound"] for r in solved if r.get("operations_bound") is not None})
    return "/".join(map(str, bounds)), f"{np.mean(np.array(gaps) <= 2):.0%}"


def spec_table(rows: list[dict]) -> str:
    """Markdown table of specs solved by subproblems: success, operations, return and time, per method."""
    lines = [
        "| method | runs | solved | operations (solved runs) | lower bound | within bound + 2 | return (mean ± 95% CI) "
        "| search s / run | compile s / run | total s / run |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        solved = [r for r in mine if r["status"] == "solved"]
        ret = results.cell([r["best_return"] for r in solved]) if solved else "–"
        ops = f"{np.mean([r['num_operations'] for r in solved]):.1f}" if solved else "–"
        bound, near = bound_cells(solved)
        lines.append(
            f"| {method} | {len(mine)} | {len(solved)}/{len(mine)} | {ops} | {bound} | {near} | {ret} "
            f"| {np.mean([r['wall_s'] for r in mine]):.1f} | {np.mean([r['compile_s'] for r in mine]):.1f} "
            f"| {np.mean([r['total_s'] for r in mine]):.1f} |"
        )
    return "\n".join(lines)
