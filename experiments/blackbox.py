"""Black-box experiments: methods × seeds on one objective, written as JSONL + PNG + a table."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm import tqdm

from experiments import plots, results
from experiments.config import ConfigError
from gtamp_jax import compiles, fields, maximize, objectives, optimizers
from gtamp_jax.maximize import maximize_seeds


@dataclasses.dataclass(frozen=True)
class ObjectiveConfig:
    """The function maximised: `name`, one of `gtamp_jax.objectives.names()`, in `dim` dimensions."""

    name: str
    dim: int

    def validate(self, prefix: str) -> None:
        if self.name not in objectives.names():
            raise ConfigError(
                f"{prefix}.name: unknown objective {self.name!r}; allowed: {', '.join(objectives.names())}"
            )
        fields.integer(f"{prefix}.", self, ("dim",), 2 if self.name == "rosenbrock" else 1)


@dataclasses.dataclass(frozen=True)
class MethodConfig:
    """One optimizer: `method` names it (`voo`, `uniform`, `doo`, `soo`, `gpucb`, `cmaes`), `label` names
    its rows and curves (default: the method), `options` are its constructor's fields (below)."""

    method: str
    label: str = ""
    options: dict[str, Any] = dataclasses.field(default_factory=dict)

    def validate(self, prefix: str) -> None:
        if self.method not in optimizers.METHODS:
            raise ConfigError(f"{prefix}.method: unknown {self.method!r}; allowed: {', '.join(optimizers.METHODS)}")
        try:
            optimizers.make(self.method, objectives.get("griewank", 2).space, 10, **self.options)
        except (ValueError, TypeError) as err:
            raise ConfigError(f"{prefix}.options: {err}") from None

    @property
    def name(self) -> str:
        return self.label or self.method


@dataclasses.dataclass(frozen=True)
class BlackboxConfig:
    """Black-box optimizers on one objective: each of `methods` runs `seeds` times (seeds 0 …) for
    `budget` evaluations, `batch` per ask; `name` names the results folder `output_dir/name`. The
    `objective` table says what is maximised."""

    kind: Literal["blackbox"]  # which schema the file follows
    name: str
    objective: ObjectiveConfig
    methods: list[MethodConfig]
    budget: int = 500
    seeds: int = 5
    batch: int = 1
    output_dir: str = "results"
    seeds_in_parallel: bool = False  # all seeds of a method in one vmapped call (JAX objectives, jit-able methods)
    compile_cache: str = ""  # compile cache: "" ($GTAMP_JAX_CACHE or ~/.cache/gtamp-jax/xla), "off" or a folder

    def validate(self, prefix: str) -> None:
        fields.integer("", self, ("budget", "seeds", "batch"), 1)
        if not self.methods:
            raise ConfigError("methods: give at least one [[methods]] table")
        labels = [m.name for m in self.methods]
        if len(set(labels)) != len(labels):
            raise ConfigError(f'methods: labels must be distinct, got {labels}; set label = "..."')
        fields.file_name("", self, "name")


def run(cfg: BlackboxConfig, raw: dict, show_progress: bool = True) -> Path:
    """Run every method × seed, writing results as each finishes; returns the results folder."""
    out = Path(cfg.output_dir) / cfg.name
    obj = objectives.get(cfg.objective.name, cfg.objective.dim)
    writer = results.Writer(out / "runs.jsonl")
    if cfg.seeds_in_parallel:
        for m in tqdm(cfg.methods, desc=cfg.name, unit="method", disable=not show_progress, leave=False):
            started = time.time()
            with compiles.counting() as built:
                runs = maximize_seeds(
                    obj.fn, obj.space, cfg.budget, range(cfg.seeds), method=m.method, batch=cfg.batch, **m.options
                )
            for seed, res in enumerate(runs):  # the seeds' one compile counts with the first
                writer.append(row(cfg, m, seed, raw, res, started, built.compiled if seed == 0 else 0))
    else:
        jobs = [(m, s) for m in cfg.methods for s in range(cfg.seeds)]
        for m, seed in tqdm(jobs, desc=cfg.name, unit="run", disable=not show_progress, leave=False):
            writer.append(one_run(cfg, m, seed, raw))
    rows = writer.rows
    plots.best_so_far(rows, out / "best_so_far.png", title=f"{obj.name}-{obj.space.dim}")
    print(summary_table(rows))
    print(f"results: {out / 'runs.jsonl'}")
    print(f"plot: {out / 'best_so_far.png'}")
    return out


def one_run(cfg: BlackboxConfig, m: MethodConfig, seed: int, raw: dict) -> dict:
    """One method × seed of `cfg`: its results row."""
    obj = objectives.get(cfg.objective.name, cfg.objective.dim)
    started = time.time()
    with compiles.counting() as built:
        res = maximize(obj.fn, obj.space, cfg.budget, method=m.method, seed=seed, batch=cfg.batch, **m.options)
    return row(cfg, m, seed, raw, res, started, built.compiled)


def row(cfg: BlackboxConfig, m: MethodConfig, seed: int, raw: dict, res, started: float, num_compiles: int) -> dict:
    return {
        "config": raw,
        "seed": seed,
        "method": m.name,
        "objective": cfg.objective.name,
        "dim": cfg.objective.dim,
        "budget": cfg.budget,
        "best_y": res.best_y,
        "best_x": res.best_x.tolist(),
        "history": res.history.tolist(),
        "num_evaluations": res.num_evaluations,
        "num_nonfinite": res.num_nonfinite,
        "wall_s": res.wall_s,
        "compile_s": res.compile_s,
        "num_compiles": num_compiles,
        "started_at": started,
        "versions": results.versions(),
        **results.provenance(),
    }


def summary_table(rows: list[dict]) -> str:
    """Markdown table: mean ± 95% CI of the final best value and seconds per run, per method."""
    lines = ["| method | runs | final best (mean ± 95% CI) | wall s/run | compiles (s) |", "|---|---|---|---|---|"]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        best = results.cell([r["best_y"] for r in mine])
        wall = np.mean([r["wall_s"] for r in mine])
        comp = f"{sum(r.get('num_compiles', 0) for r in mine)} ({np.sum([r['compile_s'] for r in mine]):.2f})"
        lines.append(f"| {method} | {len(mine)} | {best} | {wall:.3f} | {comp} |")
    return "\n".join(lines)
