"""`gtamp train CONFIG.toml`: grow search trees on training and validation instances, turn them into a
dataset, and fit the learned sampler and Q model (`docs/learning.md`).

Writes `OUTPUT_DIR/NAME/data.npz` (the dataset with its config), one checkpoint per model
(`sampler.npz`, `q.npz`) and `train.json` (losses per epoch), and prints a table of the validation
losses before and after training. Training and validation instances must not overlap.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm import tqdm

from experiments import results
from experiments.config import ConfigError
from experiments.problems import DOMAINS, ProblemConfig
from gtamp_jax import fields
from gtamp_jax.learning.train import TrainConfig

INSTANCED = tuple(name for name, schema in DOMAINS.items() if schema.INSTANCED)


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    """Trees to learn from: the `planner`'s (`options`) with `budget` simulations (evaluations for
    sequence search) on each instance, or an existing dataset file `data`. `train_instances` and
    `val_instances`: the problem instances (seeds) trained and validated on; they must not overlap."""

    budget: int = 500
    planner: Literal["voot", "sequence"] = "voot"  # sequence: best-first over κ prefixes, values backed up by max
    train_instances: list[int] = dataclasses.field(default_factory=lambda: list(range(1, 9)))
    val_instances: list[int] = dataclasses.field(default_factory=lambda: [9, 10])
    options: dict[str, Any] = dataclasses.field(default_factory=dict)
    data: str = ""


@dataclasses.dataclass(frozen=True)
class TrainRunConfig:
    """Learning from search: trees collected on the `problem`'s instances (`collect`), then each of
    `models` (`"sampler"`, `"q"`) trained with the `model` settings; `name` names the folder
    `output_dir/name` that the checkpoints and the dataset go to."""

    kind: Literal["train"]  # which schema the file follows
    name: str
    problem: ProblemConfig
    collect: CollectConfig = CollectConfig()
    model: TrainConfig = TrainConfig()  # shared by the models trained; `models` says which
    models: list[str] = dataclasses.field(default_factory=lambda: ["sampler", "q"])
    output_dir: str = "results"
    compile_cache: str = ""  # compile cache: "" ($GTAMP_JAX_CACHE or ~/.cache/gtamp-jax/xla), "off" or a folder

    def validate(self, prefix: str) -> None:
        fields.file_name("", self, "name")
        bad = [m for m in self.models if m not in ("sampler", "q")]
        if bad or not self.models:
            raise ConfigError(f"models: each must be 'sampler' or 'q', got {self.models!r}")
        c = self.collect
        if not c.data:
            if not self.problem.INSTANCED:
                raise ConfigError(
                    f"problem.domain: {self.problem.domain!r} has no instances to train and validate on; "
                    f"use one of {', '.join(INSTANCED)} or give collect.data"
                )
            fields.integer("collect.", c, ("budget",), 1)
            if not c.train_instances or not c.val_instances:
                raise ConfigError("collect: give train_instances and val_instances (seeds of problem instances)")
            try:
                _search_config(c).validate()
            except (TypeError, ValueError) as err:
                raise ConfigError(f"collect.options ({c.planner}): {err}") from None
            if shared := sorted(set(c.train_instances) & set(c.val_instances)):
                raise ConfigError(
                    f"collect: instances {shared} are in both train_instances and val_instances; "
                    "training and validation instances must not overlap"
                )
        if self.model.kind != "sampler":
            raise ConfigError('model.kind: say which models to train with models = ["sampler", "q"] instead')


def _search_config(c: CollectConfig):
    from gtamp_jax import sequence_search, voot

    return (voot.VOOTConfig if c.planner == "voot" else sequence_search.SequenceConfig).of(**c.options)


def collect(cfg: TrainRunConfig, show_progress: bool = True):
    """The dataset of `cfg`: read from `collect.data`, or one search tree per instance."""
    from gtamp_jax import sequence_search, voot
    from gtamp_jax.learning import dataset

    c = cfg.collect
    if c.data:
        try:
            return dataset.load(c.data)
        except (FileNotFoundError, ValueError) as err:
            raise ConfigError(f"collect.data: {err}") from None
    parts = []
    instances = list(c.train_instances) + list(c.val_instances)
    for i in tqdm(instances, desc="collect", unit="tree", disable=not show_progress, leave=False):
        problem = cfg.problem.with_instance(i).make()
        planner = voot if c.planner == "voot" else sequence_search
        res = planner.search(problem, c.budget, seed=i, config=_search_config(c))
        parts.append(dataset.from_tree(problem, res.tree, res.states, instance=i))
    meta = {
        "problem": cfg.problem.resolved(),
        "collect": dataclasses.asdict(c),
        "train_instances": list(c.train_instances),
        "val_instances": list(c.val_instances),
    }
    return dataset.concat(parts), meta


def run(cfg: TrainRunConfig, raw: dict, show_progress: bool = True) -> Path:
    from gtamp_jax.learning import dataset, fit, save_checkpoint
    from gtamp_jax.problem import padded

    out = Path(cfg.output_dir) / cfg.name
    data, meta = collect(cfg, show_progress)
    if not cfg.collect.data:
        dataset.save(out / "data.npz", data, meta)
    train_ids, val_ids = meta["train_instances"], meta["val_instances"]
    train, val = data.where(np.isin(data.instance, train_ids)), data.where(np.isin(data.instance, val_ids))
    problem = cfg.problem.with_instance(val_ids[0]).make()
    used = padded(problem).used
    lines = ["| model | rows (train / val) | val loss before | val loss after | best epoch |", "|---|---|---|---|---|"]
    report = {"config": raw, "versions": results.versions(), "models": {}}
    for kind in cfg.models:
        try:
            ckpt = fit(
                dataclasses.replace(cfg.model, kind=kind), train, val, used, problem.horizon, progress=show_progress
            )
        except ValueError as err:
            raise ConfigError(f"model ({kind}): {err}") from None
        ckpt.meta["data"] = meta
        save_checkpoint(out / f"{kind}.npz", ckpt)
        m = ckpt.meta
        report["models"][kind] = m
        lines.append(
            f"| {kind} | {m['rows'][0]} / {m['rows'][1]} | {m['initial_val']:.4g} | {m['best_val']:.4g} | "
            f"{m['best_epoch']} |"
        )
    (out / "train.json").write_text(json.dumps(report, default=str))
    print("\n".join(lines))
    for kind in cfg.models:
        print(f"checkpoint: {out / (kind + '.npz')}")
    return out
