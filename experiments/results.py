"""Results files: JSONL rows written atomically, run metadata, and confidence intervals."""

from __future__ import annotations

import json
import math
import os
import platform
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np
from scipy import stats


class Writer:
    """Keeps the rows of one results file; each append rewrites it through a rename, so an
    interrupted run leaves the previous complete file, never a half-written line."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.rows: list[dict] = []

    def append(self, row: dict) -> None:
        self.rows.append(row)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as fh:
                for r in self.rows:
                    fh.write(json.dumps(r, allow_nan=True) + "\n")
            os.replace(tmp, self.path)
        except BaseException:
            os.unlink(tmp)
            raise


def read(path: Path) -> list[dict]:
    with open(path) as fh:
        return [json.loads(line) for line in fh if line.strip()]


def versions() -> dict[str, str]:
    names = ("gtamp-jax", "jax", "jaxlib", "numpy", "cma", "mujoco", "mujoco-mjx", "optax")
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def mean_ci(values) -> tuple[float, float]:
    """Mean and half-width of the 95% Student-t interval (0 for a single value)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return -math.inf, 0.0
    if v.size == 1:
        return float(v[0]), 0.0
    half = stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size)
    return float(v.mean()), float(half)


def cell(values) -> str:
    """`mean ± half-width` of the finite values, saying how many non-finite ones it left out."""
    v = np.asarray(values, dtype=np.float64)
    mean, half = mean_ci(v)
    dropped = int(np.sum(~np.isfinite(v)))
    return f"{fmt(mean)} ± {fmt(half)}" + (f" ({dropped} non-finite left out)" if dropped else "")


def fmt(x: float) -> str:
    return f"{x:.4g}"


def _code_commit() -> str:
    """The commit of the code this process loaded, `+dirty` when the code (not the results under
    `benchmarks/` or `results/`) had uncommitted changes."""
    import subprocess

    def git(*args: str) -> str:
        try:
            return subprocess.run(
                ["git", *args], capture_output=True, text=True, check=True, cwd=Path(__file__).resolve().parents[1]
            ).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return ""

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = bool(
        git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)benchmarks", ":(exclude)results")
    )
    return commit + ("+dirty" if dirty else "")


_LOADED = _code_commit()  # taken at import: a long benchmark's rows name the code they ran, not a later HEAD


def cpu_model() -> str:
    """The processor, as `/proc/cpuinfo` names it, with its family and model numbers where the name is
    as vague as a virtual machine's ("AMD EPYC"): machines of one kind differ by 2× and more in speed,
    so a row's seconds are read against the processor that made them."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine()
    fields: dict[str, str] = {}
    for line in info.splitlines():
        name, _, value = line.partition(":")
        fields.setdefault(name.strip(), value.strip())
    model = fields.get("model name") or platform.processor() or platform.machine()
    if "cpu family" in fields and "model" in fields:
        model += f" (family {fields['cpu family']}, model {fields['model']})"
    return model


def committed(rows: list[dict], table: str) -> list[dict]:
    """`rows`, refused (ValueError) where any of them comes from an uncommitted tree (`+dirty`) or names no
    commit: a table is made from code that can be checked out again."""
    loose = sorted({str(r.get("commit", "none")) for r in rows if "+dirty" in str(r.get("commit", "+dirty"))})
    if loose:
        count = sum("+dirty" in str(r.get("commit", "+dirty")) for r in rows)
        raise ValueError(
            f"{table}: {count} of {len(rows)} rows come from uncommitted trees or name no commit ({', '.join(loose)}); "
            "commit the code and run them again, or leave them out"
        )
    return rows


def provenance() -> dict[str, str]:
    """The commit of the code that made a row (as loaded by this process), the UTC date it was made and
    the processor it ran on."""
    import datetime

    return {
        "commit": _LOADED,
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d"),
        "cpu": cpu_model(),
    }
