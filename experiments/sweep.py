"""`gtamp sweep CONFIG.toml`: a grid or random sample over any config keys × methods × seeds, resumable.

The config is an ordinary experiment config (blackbox or planning) plus a `[sweep]` table:

    [sweep]
    mode = "grid"                  # or "random": `samples` settings drawn with `seed`
    workers = 2                    # local worker processes (default: the core count)
    [sweep.params]                 # dotted keys as on the command line; list indices as numbers
    budget = [200, 500]
    "methods.0.options.omega" = [0.1, 0.3]
    # random mode also takes ranges: "objective.dim" = { low = 2, high = 10, int = true, log = false }

Every (setting, method, seed) is one run with a stable key — a hash of the resolved config, the method
and the seed — written atomically to `OUTPUT_DIR/NAME/runs/KEY.json` as soon as it finishes (by the
driver, so a remote worker needs no shared disk). Running the sweep again skips every run whose file
is there and holds that run; a file that does not parse or holds another run is reported by name and
its run done again. Runs execute in local worker processes, each with its own JAX runtime, or as Ray
tasks (`--ray [ADDRESS]`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from experiments.config import ConfigError, apply_overrides, from_dict

__all__ = ["Job", "jobs", "load_finished", "main_sweep", "run_job", "settings"]

MODES = ("grid", "random")


def _schemas() -> dict:
    from experiments import blackbox, planning

    return {"blackbox": blackbox.BlackboxConfig, "planning": planning.PlanningConfig}


@dataclasses.dataclass(frozen=True)
class Job:
    """One run of a sweep."""

    key: str
    setting: dict[str, Any]  # the swept keys and their values
    config: dict  # the resolved raw config (without `[sweep]`)
    method: str  # its label
    seed: int


def _check_table(sweep: Any) -> dict:
    if not isinstance(sweep, dict):
        raise ConfigError("sweep: expected a [sweep] table with mode and [sweep.params]")
    allowed = {"mode", "samples", "seed", "workers", "params"}
    if unknown := set(sweep) - allowed:
        raise ConfigError(f"sweep: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    mode = sweep.get("mode", "grid")
    if mode not in MODES:
        raise ConfigError(f"sweep.mode: must be 'grid' or 'random', got {mode!r}")
    params = sweep.get("params")
    if not isinstance(params, dict) or not params:
        raise ConfigError("sweep.params: give at least one key to sweep, e.g. budget = [100, 200]")
    for name, values in params.items():
        where = f"sweep.params.{name}"
        if isinstance(values, list):
            if not values:
                raise ConfigError(f"{where}: empty list of values; give at least one")
        elif isinstance(values, dict) and mode == "random":
            if set(values) - {"low", "high", "int", "log"} or not {"low", "high"} <= set(values):
                raise ConfigError(f"{where}: a range needs low and high (optional int, log), got {values}")
            if not values["low"] < values["high"] or (values.get("log") and values["low"] <= 0):
                raise ConfigError(f"{where}: need 0 < low < high for log ranges and low < high always, got {values}")
        else:
            raise ConfigError(
                f"{where}: expected a list of values"
                + (" or a {low, high} range" if mode == "random" else ' (ranges need mode = "random")')
            )
    if mode == "random":
        samples = sweep.get("samples")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ConfigError(f"sweep.samples: random mode needs an integer >= 1, got {samples!r}")
    workers = sweep.get("workers", os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"sweep.workers: must be an integer >= 1, got {workers!r}")
    return sweep


def settings(sweep: dict) -> list[dict[str, Any]]:
    """The swept values of every setting: the grid's product, or `samples` draws."""
    params = sweep["params"]
    if sweep.get("mode", "grid") == "grid":
        names = list(params)
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(params[n] for n in names))]
    rng = np.random.default_rng(int(sweep.get("seed", 0)))
    out = []
    for _ in range(sweep["samples"]):
        setting = {}
        for name, spec in params.items():
            if isinstance(spec, list):
                setting[name] = spec[int(rng.integers(len(spec)))]
                continue
            lo, hi = float(spec["low"]), float(spec["high"])
            v = math.exp(rng.uniform(math.log(lo), math.log(hi))) if spec.get("log") else rng.uniform(lo, hi)
            setting[name] = int(round(v)) if spec.get("int") else float(v)
        out.append(setting)
    return out


def _resolve(raw: dict, setting: dict[str, Any]) -> dict:
    """`raw` without `[sweep]`, with the setting's values applied (the schema then names unknown keys)."""
    data = json.loads(json.dumps({k: v for k, v in raw.items() if k != "sweep"}))
    for name, value in setting.items():
        node, parts = data, name.split(".")
        for i, part in enumerate(parts[:-1] + [None]):
            last = part is None
            part = parts[-1] if last else part
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ConfigError(f"sweep.params.{name}: {'.'.join(parts[: i + 1])} is not an index of the list")
                if last:
                    node[int(part)] = value
                else:
                    node = node[int(part)]
            elif not isinstance(node, dict):
                raise ConfigError(f"sweep.params.{name}: {'.'.join(parts[:i])} is not a table")
            elif last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
    return data


def _relevant(setting: dict[str, Any], method: int) -> dict[str, Any]:
    """The swept values that concern method `method` (other methods' options dropped)."""
    return {k: v for k, v in setting.items() if not (k.startswith("methods.") and k.split(".")[1] != str(method))}


def run_key(config: dict, method: str, seed: int) -> str:
    blob = json.dumps({"config": config, "method": method, "seed": seed}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def jobs(raw: dict) -> tuple[list[Job], dict]:
    """Every run of the sweep in `raw`, validated: each setting's config is checked against its schema."""
    sweep = _check_table(raw.get("sweep"))
    kind = raw.get("kind")
    schemas = _schemas()
    if kind not in schemas:
        raise ConfigError(f"kind: must be one of {', '.join(repr(k) for k in schemas)}, got {kind!r}")
    out, seen = [], set()
    for setting in settings(sweep):
        config = _resolve(raw, setting)
        try:
            cfg = from_dict(schemas[kind], config)
        except ConfigError as err:
            raise ConfigError(f"sweep setting {setting}: {err}") from None  # names the key, e.g. objective.dimm
        labels = [m.label if kind == "planning" else m.name for m in cfg.methods]
        for i, label in enumerate(labels):
            # a run's config holds its own method only: settings that differ in another method's
            # options share this method's runs
            own = {**config, "methods": [config["methods"][i]]}
            for seed in range(cfg.seeds):
                key = run_key(own, label, seed)
                if key not in seen:
                    seen.add(key)
                    out.append(Job(key, _relevant(setting, i), own, label, seed))
    return out, sweep


def run_job(job: Job) -> dict:
    """Execute one run (in whatever process): the results row of its experiment kind."""
    from experiments import blackbox, planning
    from gtamp_jax import compiles

    kind = job.config["kind"]
    if kind == "blackbox":
        cfg = from_dict(blackbox.BlackboxConfig, job.config)
        compiles.use_persistent_cache(cfg.compile_cache)
        method = next(m for m in cfg.methods if m.name == job.method)
        row = blackbox.one_run(cfg, method, job.seed, job.config)
    else:
        cfg = from_dict(planning.PlanningConfig, job.config)
        compiles.use_persistent_cache(cfg.compile_cache)
        method = next(m for m in cfg.methods if m.label == job.method)
        row = planning.one_run(cfg, method, job.seed, job.config)
    return {"key": job.key, "setting": job.setting, **row}


def _write(path: Path, row: dict) -> None:
    """Write `row` to `path` through a temporary file and a rename: a kill leaves the old file or none."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(row, fh, allow_nan=True)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def load_finished(folder: Path, wanted: list[Job], report: Callable[[str], None]) -> set[str]:
    """Keys of `wanted` whose result files hold that very run; bad files are reported by name."""
    done = set()
    for stale in folder.glob(".*.tmp"):
        stale.unlink()  # an interrupted write: never a result
    for job in wanted:
        path = folder / f"{job.key}.json"
        if not path.exists():
            continue
        try:
            row = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            report(f"sweep: {path} is corrupt ({err}); running it again")
            continue
        if (
            not isinstance(row, dict)
            or row.get("key") != job.key
            or row.get("seed") != job.seed
            or row.get("method") != job.method
            or row.get("config") != job.config
        ):
            report(f"sweep: {path} holds another run than its name says; running it again")
            continue
        done.add(job.key)
    return done


def _local(todo: list[Job], workers: int) -> Iterator[dict]:
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(min(workers, len(todo)), mp_context=ctx) as pool:
        futures = [pool.submit(run_job, j) for j in todo]
        for f in as_completed(futures):
            yield f.result()


def _ray(todo: list[Job], address: str | None) -> Iterator[dict]:
    try:
        import ray
    except ImportError:
        raise ConfigError('--ray: Ray is not installed; install it with  python -m pip install -e ".[ray]"') from None
    root = str(Path(__file__).resolve().parent.parent)
    ray.init(
        address=address or None,
        runtime_env={"env_vars": {"PYTHONPATH": root}},
        include_dashboard=False,
        log_to_driver=False,
        ignore_reinit_error=True,
    )
    try:
        task = ray.remote(run_job)
        pending = [task.remote(j) for j in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        ray.shutdown()


def main_sweep(
    path: str, ray_address: str | None | bool = False, quiet: bool = False, overrides: list[str] = ()
) -> int:
    """Run (or finish) the sweep in `path`; print what was skipped, run and where the files are."""
    from experiments.config import read

    raw = apply_overrides(read(path), list(overrides))
    todo_all, sweep = jobs(raw)
    name = raw.get("name", Path(path).stem)
    folder = Path(raw.get("output_dir", "results")) / name / "runs"
    say = (lambda m: None) if quiet else (lambda m: print(m, file=sys.stderr))
    done = load_finished(folder, todo_all, lambda m: print(m, file=sys.stderr))
    todo = [j for j in todo_all if j.key not in done]
    print(f"sweep {name}: {len(todo_all)} runs, {len(done)} finished before, {len(todo)} to run")
    if todo:
        source = (
            _ray(todo, ray_address if isinstance(ray_address, str) else None)
            if ray_address is not False
            else _local(todo, sweep.get("workers", os.cpu_count() or 1))
        )
        for i, row in enumerate(source, 1):
            _write(folder / f"{row['key']}.json", row)
            say(f"[{i}/{len(todo)}] {row['method']} seed {row['seed']} {row['setting']}")
    print(f"results: {folder}")
    return 0
