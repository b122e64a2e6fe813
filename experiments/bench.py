"""What the planning benchmark scripts share: their command line, resumable results files, a worker
pool of separate JAX processes, and the mean ± CI table of one number per domain and method."""

from __future__ import annotations

import argparse
import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from experiments import plots, results


def arguments(
    doc: str,
    out: str,
    domains: list[tuple[str, int]],
    argv: list[str] | None,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    if extra is not None:
        extra(parser)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budget", type=int, default=10_000)
    parser.add_argument("--jobs", type=int, default=2, help="worker processes, each with its own JAX runtime")
    parser.add_argument("--out", default=out)
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    parser.add_argument("--resume", action="store_true", help="keep the runs already in OUT and run the rest")
    parser.add_argument("--domains", nargs="*", default=[f"{n}-{d}" for n, d in domains], help="e.g. griewank-10")
    args = parser.parse_args(argv)
    args.wanted = [(n, d) for n, d in domains if f"{n}-{d}" in args.domains]
    return args


def resumable(path: Path, key: Callable[[dict], tuple], resume: bool) -> tuple[results.Writer, set]:
    """A writer holding the finished rows of `path` (when resuming) and the keys of those rows."""
    writer = results.Writer(path)
    if resume and path.exists():
        for row in results.read(path):
            writer.append(row)
    return writer, {key(r) for r in writer.rows}


def _end_with(parent: int) -> None:
    """A worker's initializer: a thread that ends the worker once the process that started it is gone,
    so that a benchmark killed mid-run leaves no runs behind holding the cores; and JAX's persistent
    compilation cache (`$GTAMP_JAX_CACHE`, "off" for none), so that workers after the first compile little."""
    from gtamp_jax import compiles

    compiles.use_persistent_cache()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def pool(jobs: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        jobs, mp_context=multiprocessing.get_context("spawn"), initializer=_end_with, initargs=(os.getpid(),)
    )


def run_all(
    fn: Callable[..., dict], jobs: list[tuple], workers: int, writer: results.Writer, say: Callable[[dict], str]
) -> None:
    """`fn(*job)` for every job in `workers` processes, each row appended to `writer` (and `say`-ed) as it finishes."""
    with pool(workers) as ex:
        futures = [ex.submit(fn, *job) for job in jobs]
        for future in as_completed(futures):
            row = future.result()
            writer.append(row)
            print(say(row), flush=True)


def sort_and_plot(
    rows: list[dict], domains: list[tuple[str, int]], methods: list[str], out: Path, xlabel: str
) -> list[dict]:
    """`rows` in domain, method and seed order, after writing each domain's best-so-far PNG to `out`."""
    rows = sorted(
        rows, key=lambda r: (domains.index((r["objective"], r["dim"])), methods.index(r["method"]), r["seed"])
    )
    for name, dim in domains:
        mine = [r for r in rows if r["objective"] == name and r["dim"] == dim]
        if mine:
            plots.best_so_far(
                mine,
                out / f"{name}{dim}.png",
                title=f"{name}-{dim}, horizon 20",
                xlabel=xlabel,
                ylabel="best return so far",
            )
    return rows


def table(
    rows: list[dict], domains: list[tuple[str, int]], methods: list[str], cell: Callable[[list[dict]], str]
) -> list[str]:
    """Markdown lines: one row per domain, one column per method, `cell(runs)` in each (— if none)."""
    by: dict = {}
    for r in rows:
        by.setdefault((r["objective"], r["dim"], r["method"]), []).append(r)
    lines = ["| domain | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for name, dim in domains:
        cols = [cell(by[(name, dim, m)]) if (name, dim, m) in by else "—" for m in methods]
        lines.append(f"| {name}-{dim} | " + " | ".join(cols) + " |")
    return lines


def at_seconds(row: dict, seconds: float) -> float:
    """The best return a run had reached after `seconds` of search (−inf before its first point): a
    batched run read at an unbatched run's wall time."""
    t, h = np.asarray(row["seconds"]), np.asarray(row["history"])
    done = np.flatnonzero(t <= seconds)
    return float(h[done[-1]]) if len(done) else -np.inf
