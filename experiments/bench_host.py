"""Where a host objective's evaluation goes under VOO at batch 1: the loop, one call, the dispatch.

    python -m experiments.bench_host [--dims 2 20] [--repeats 5]

`maximize` drives a host (NumPy) objective from Python with one jitted tell-and-ask per evaluation;
the same run with the objective written in JAX is one compiled loop, the same VOO work without a call
per evaluation. Both run the sphere at 100·d evaluations, alternated in one process. Beside them, at
a half-full archive: one tell-and-ask call alone (the call donates its state, so the archive is
refilled every 50 calls, outside the timing), a jitted call that only passes the same state
through (what any call with that state costs), and one host callback from inside a compiled loop
(`jax.pure_callback`, the way a compiled loop could reach a host objective). Medians over `repeats`
runs and over 1000 calls; the callback's is the mean of a loop of 1000. Rows go to
`benchmarks/host/runs.jsonl`, the table to the `host` section.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments import bench, results
from experiments.bench_blackbox import write_section
from gtamp_jax import Box, maximize, optimizers
from gtamp_jax.maximize import _tell_then_ask
from gtamp_jax.threefry import unrolled

CALLS = 1000
COLUMNS = {
    "host_ms": "host loop, ms / evaluation",
    "jit_ms": "compiled loop, ms / evaluation",
    "call_ms": "one tell-and-ask call, ms",
    "pass_ms": "a call passing the state through, ms",
    "callback_ms": "one host callback in a compiled loop, ms",
}


def _median_call(fn, calls: int = CALLS) -> float:
    """Median milliseconds of `fn()`, its result waited for."""
    jax.block_until_ready(fn())
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def _median_step(step, fresh, calls: int = CALLS, every: int = 50) -> float:
    """Median milliseconds of `state = step(state)` for a step that consumes (donates) its state, which
    `fresh()` refills every `every` calls outside the timing, so the archive stays near its size."""
    times = []
    state = jax.block_until_ready(step(fresh()))
    for c in range(calls):
        if c % every == 0:
            state = jax.block_until_ready(fresh())
        t0 = time.perf_counter()
        state = jax.block_until_ready(step(state))
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def measure(dim: int, repeats: int) -> dict:
    space = Box(np.full(dim, -5.0), np.full(dim, 5.0))
    budget = 100 * dim
    host, jit = [], []

    def on_host(x):  # one function each, so that the compiled loop is cached across seeds
        return -np.sum(x**2, axis=1)

    def in_jax(x):
        return -jnp.sum(x**2, axis=1)

    for seed in range(repeats + 1):  # the first pair compiles
        h = maximize(on_host, space, budget, seed=seed, jax_objective=False)
        j = maximize(in_jax, space, budget, seed=seed, jax_objective=True)
        if seed:
            host.append(1e3 * h.wall_s / budget)
            jit.append(1e3 * j.wall_s / budget)

    opt = optimizers.make("voo", space, budget)
    points = np.random.default_rng(0).uniform(-5.0, 5.0, (budget // 2, dim)).astype(np.float32)

    def half_full():
        return opt.tell(opt.init(), points, -np.sum(points**2, axis=1))

    state = half_full()
    x, y, key = points[:1], np.zeros(1, np.float32), unrolled(jax.random.key(0))  # the host loop's kind of key
    zero, one = np.float32(0.0), np.int32(1)
    call = _median_step(lambda s: _tell_then_ask(opt, s, x, y, zero, key, one, 1)[1], half_full)
    passing = jax.jit(lambda s, x, y, shift, k, i: (x + shift, s._replace(count=s.count + i)))
    pass_ = _median_call(lambda: passing(state, x, y, zero, key, one)[0])

    shape = jax.ShapeDtypeStruct((1,), jnp.float32)
    looped = jax.jit(
        lambda v, n: jax.lax.fori_loop(0, n, lambda i, v: jax.pure_callback(lambda a: a * 0.5, shape, v), v)
    )
    v = jnp.ones(1, jnp.float32)
    jax.block_until_ready(looped(v, CALLS))
    t0 = time.perf_counter()
    jax.block_until_ready(looped(v, CALLS))
    callback = 1e3 * (time.perf_counter() - t0) / CALLS
    return {
        "dim": dim,
        "budget": budget,
        "repeats": repeats,
        "host_ms": statistics.median(host),
        "jit_ms": statistics.median(jit),
        "call_ms": call,
        "pass_ms": pass_,
        "callback_ms": callback,
        **results.provenance(),
    }


def summarise(rows: list[dict], command: str) -> str:
    out = [
        f"Command: `{command}`. Machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}. "
        "VOO's defaults through `maximize`, batch 1, the sphere at 100·d evaluations: a NumPy objective "
        "(the host loop, one jitted tell-and-ask per evaluation) and the same objective in JAX (one compiled "
        "loop), alternated in one process, compile excluded; then, at a half-full archive, one tell-and-ask "
        "call alone (it consumes its state: the archive is refilled every 50 calls), a jitted call that "
        "only passes the same state through, and one `jax.pure_callback` round trip inside a compiled loop. "
        "Medians over the runs and over 1000 calls; the callback's is the mean of a loop of 1000. "
        "Processors of this machine kind differ by more than 2× in these times: compare rows of one processor.",
        "",
        "| d | commit (date) | processor | " + " | ".join(COLUMNS.values()) + " |",
        "|---|---|---|" + "---|" * len(COLUMNS),
    ]
    for r in rows:
        cells = " | ".join(f"{r[k]:.3f}" for k in COLUMNS)
        out.append(f"| {r['dim']} | {r['commit']} ({r['date']}) | {r.get('cpu', 'not recorded')} | {cells} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", type=int, nargs="+", default=[2, 20])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default="benchmarks/host/runs.jsonl")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    if args.repeats < 1 or any(d < 1 for d in args.dims):
        parser.error("--repeats and every --dims value must be integers >= 1")
    writer, _ = bench.resumable(Path(args.out), lambda r: (r["commit"], r["dim"]), True)  # earlier commits stay
    for dim in args.dims:
        row = measure(dim, args.repeats)
        writer.append(row)
        print({k: row[k] for k in ("dim", *COLUMNS)})
    command = f"python -m experiments.bench_host --dims {' '.join(map(str, args.dims))} --repeats {args.repeats}"
    write_section(Path(args.results), "host", summarise(writer.rows, command))
    print(f"wrote {args.results}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
