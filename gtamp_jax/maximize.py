"""One call to maximise a black-box function with any optimizer of `gtamp_jax.optimizers`.

With a JAX objective and a jit-able optimizer the whole ask → evaluate → tell loop is one jitted
`lax.fori_loop`, compiled once (compile seconds reported apart). Otherwise Python drives the loop and
calls the objective on NumPy arrays.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax import optimizers
from gtamp_jax.spaces import Box
from gtamp_jax.threefry import unrolled

__all__ = ["MaximizeResult", "maximize", "maximize_seeds"]


@dataclasses.dataclass(frozen=True)
class MaximizeResult:
    best_x: np.ndarray  # [d] best point (the first evaluated point if none was finite)
    best_y: float  # its value; −inf when every evaluation was non-finite
    history: np.ndarray  # [budget] best finite value after each evaluation (−inf before the first)
    num_evaluations: int
    num_nonfinite: int  # evaluations that returned NaN or ±inf (ranked worst)
    wall_s: float  # seconds of the run itself, compile excluded
    compile_s: float  # seconds spent tracing and compiling in this call (0 if cached or on the host path)
    points: np.ndarray  # [budget, d] every evaluated point, in order
    values: np.ndarray  # [budget] their raw values
    path: str = "host"  # "jit": the whole loop compiled around a JAX objective; "host": f called on NumPy arrays


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _traces_as_jax(f: Callable, n: int, d: int) -> bool:
    """Whether `f` maps a traced `[n, d]` array to `[n]` (i.e. is a vectorised JAX function). Only JAX's
    own "this is not traceable" errors (a NumPy conversion, a Python `float` or `if` on a traced value)
    send `f` to the host; any other error of a JAX function is raised as it is."""
    try:
        out = jax.eval_shape(f, jax.ShapeDtypeStruct((n, d), jnp.float32))
    except jax.errors.JAXTypeError:
        return False
    except Exception as err:
        raise ValueError(
            f"f failed while traced as a JAX function [n, d] -> [n] ({type(err).__name__}: {err}); "
            "fix it, or pass jax_objective=False to call it on NumPy arrays"
        ) from err
    return getattr(out, "shape", None) == (n,)


def _result(points: np.ndarray, values: np.ndarray, wall_s: float, compile_s: float, path: str) -> MaximizeResult:
    finite = np.isfinite(values)
    ranked = np.where(finite, values, -np.inf)
    history = np.maximum.accumulate(ranked)
    best = int(np.argmax(ranked))
    return MaximizeResult(
        best_x=points[best],
        best_y=float(ranked[best]),
        history=history,
        num_evaluations=int(values.size),
        num_nonfinite=int(np.sum(~finite)),
        wall_s=wall_s,
        compile_s=compile_s,
        points=points,
        values=values,
        path=path,
    )


def maximize(
    f: Callable,
    space: Box,
    budget: int,
    method: str = "voo",
    seed: int = 0,
    batch: int = 1,
    jax_objective: bool | None = None,
    **options: Any,
) -> MaximizeResult:
    """Maximise `f` over `space` with `budget` evaluations asked `batch` at a time.

    `f` maps `[n, d] -> [n]`: a vectorised JAX function (detected by tracing it, or forced with
    `jax_objective`) or any Python callable on NumPy arrays. `options` go to the optimizer's
    constructor (e.g. `omega=0.1, form="optimistic"` for VOO). A host objective's float64 values reach
    VOO's float32 archive relative to the best so far, so that values closer than |f_opt|·1e-7 still
    rank; the result holds the values as `f` returned them.
    """
    if not isinstance(space, Box):
        raise ValueError(f"space must be a gtamp_jax.Box, got {type(space).__name__}")
    budget = _positive_int(budget, "budget")
    batch = _positive_int(batch, "batch")
    if not callable(f):
        raise ValueError("f must be callable: [n, d] -> [n]")
    opt = optimizers.make(method, space, budget, **options)
    key = jax.random.key(int(seed))
    use_jax = _traces_as_jax(f, batch, space.dim) if jax_objective is None else bool(jax_objective)
    if use_jax and not _traces_as_jax(f, batch, space.dim):
        raise ValueError("jax_objective=True but f does not trace as a JAX function [n, d] -> [n]")
    if use_jax and opt.jittable:
        return _maximize_jit(f, opt, space, budget, batch, key)
    return _maximize_host(f, opt, space, budget, batch, key)


def maximize_seeds(
    f: Callable,
    space: Box,
    budget: int,
    seeds: Sequence[int],
    method: str = "voo",
    batch: int = 1,
    jax_objective: bool | None = None,
    **options: Any,
) -> list[MaximizeResult]:
    """`maximize` for every seed of `seeds`. With a JAX objective and a jit-able optimizer the seeds run
    as one vmapped call (the numbers of one call per seed, up to float rounding: VOO's quadratic model
    fits differently batched, and a path can drift from there); otherwise one after another. Each
    result's `wall_s` is the shared call's seconds divided by the seed count."""
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    budget = _positive_int(budget, "budget")
    batch = _positive_int(batch, "batch")
    opt = optimizers.make(method, space, budget, **options)
    use_jax = _traces_as_jax(f, batch, space.dim) if jax_objective is None else bool(jax_objective)
    if not (use_jax and opt.jittable):
        return [maximize(f, space, budget, method, s, batch, jax_objective, **options) for s in seeds]
    t0 = time.perf_counter()
    compiled, fresh = _compiled_loop(f, opt, space, budget, batch, len(seeds))
    compile_s = time.perf_counter() - t0 if fresh else 0.0
    keys = jax.vmap(jax.random.key)(jnp.asarray(seeds))
    t0 = time.perf_counter()
    xs, ys = jax.block_until_ready(compiled(keys))
    wall_s = (time.perf_counter() - t0) / len(seeds)
    xs, ys = np.asarray(xs, np.float64), np.asarray(ys, np.float64)
    return [_result(xs[i], ys[i], wall_s, compile_s if i == 0 else 0.0, "jit") for i in range(len(seeds))]


def _maximize_jit(f, opt, space: Box, budget: int, batch: int, key: jax.Array) -> MaximizeResult:
    t0 = time.perf_counter()
    compiled, fresh = _compiled_loop(f, opt, space, budget, batch)
    compile_s = time.perf_counter() - t0 if fresh else 0.0
    t0 = time.perf_counter()
    xs, ys = jax.block_until_ready(compiled(key))
    wall_s = time.perf_counter() - t0
    return _result(np.asarray(xs, np.float64), np.asarray(ys, np.float64), wall_s, compile_s, "jit")


_LOOPS: dict[tuple, Callable] = {}
_MAX_LOOPS = 64


def _compiled_loop(f, opt, space: Box, budget: int, batch: int, seeds: int = 0) -> tuple[Callable, bool]:
    """The compiled search loop for this (objective, optimizer, budget, batch), compiled at most once;
    with `seeds` > 0, vmapped over that many keys."""
    cache_key = (f, opt, space, budget, batch, seeds)
    if cache_key in _LOOPS:
        return _LOOPS[cache_key], False
    run = _loop(f, opt, space, budget, batch)
    if seeds:
        keys = jax.vmap(jax.random.key)(jnp.arange(seeds))
        compiled = jax.jit(jax.vmap(run)).lower(keys).compile()
    else:
        compiled = jax.jit(run).lower(jax.random.key(0)).compile()
    if len(_LOOPS) >= _MAX_LOOPS:
        _LOOPS.pop(next(iter(_LOOPS)))
    _LOOPS[cache_key] = compiled
    return compiled, True


def _loop(f, opt, space: Box, budget: int, batch: int) -> Callable:
    """The whole ask → evaluate → tell loop as one traceable function of the key."""
    num_full, rest = divmod(budget, batch)

    def run(key):
        k_init, k_loop = jax.random.split(key)
        state = opt.init(k_init)
        xs = jnp.zeros((budget, space.dim), jnp.float32)
        ys = jnp.zeros((budget,), jnp.float32)

        def iteration(i, n, carry):
            state, xs, ys = carry
            x, state = opt.ask(jax.random.fold_in(k_loop, i), state, n)
            y = jnp.asarray(f(x), jnp.float32)
            state = opt.tell(state, x, y)
            start = i * batch
            return state, jax.lax.dynamic_update_slice(xs, x, (start, 0)), jax.lax.dynamic_update_slice(ys, y, (start,))

        carry = jax.lax.fori_loop(0, num_full, lambda i, c: iteration(i, batch, c), (state, xs, ys))
        if rest:
            carry = iteration(num_full, rest, carry)
        return carry[1], carry[2]

    return run


@functools.partial(jax.jit, static_argnames=("opt", "n"), donate_argnames=("state",))
def _tell_then_ask(opt, state, x, y, shift, key, i, n: int):
    """A jit-able optimizer's work of one host iteration in one call: move the values' origin by
    `shift`, tell `x, y`, ask the next `n` points with `fold_in(key, i)`. The state is donated, so the
    tell writes into the archive instead of copying it."""
    if hasattr(opt, "shift"):
        state = opt.shift(state, shift)
    state = opt.tell(state, x, y)
    return opt.ask(jax.random.fold_in(key, i), state, n)


def _maximize_host(f, opt, space: Box, budget: int, batch: int, key: jax.Array) -> MaximizeResult:
    """Python drives the loop. A jit-able optimizer's tell and next ask are one jitted call an iteration
    (the host's cost per evaluation is then mostly dispatch); its float32 values are told relative to the
    best value so far, moved with `shift` when that rises, so that values closer than |f_opt|·1e-7 rank."""
    k_init, k_loop = jax.random.split(key)
    k_loop = unrolled(k_loop)  # the same draws, without the CPU's hash loops: a call makes a dozen small hashes
    xs = np.zeros((budget, space.dim))
    ys = np.zeros(budget)
    t0 = time.perf_counter()
    state = opt.init(k_init)
    relative = hasattr(opt, "shift")
    origin = None
    done, i = 0, 0
    x, state = opt.ask(jax.random.fold_in(k_loop, 0), state, min(batch, budget))
    while True:
        n = min(batch, budget - done)
        x_host = np.asarray(x, np.float64)
        y = np.asarray(f(x_host), dtype=np.float64)
        if y.shape != (n,):
            raise ValueError(f"f must return shape [{n}] for a batch of {n} points, got {y.shape}")
        xs[done : done + n], ys[done : done + n] = x_host, y
        done, i = done + n, i + 1
        if done >= budget:
            break
        moved = 0.0
        if relative and np.isfinite(y).any():
            top = float(np.max(y[np.isfinite(y)]))
            if origin is None:
                origin = top
            elif top > origin:
                moved, origin = top - origin, top
        told = y if origin is None else y - origin
        following = min(batch, budget - done)
        if opt.jittable:
            x, state = _tell_then_ask(
                opt, state, x, told.astype(np.float32), np.float32(moved), k_loop, np.int32(i), following
            )
        else:
            state = opt.tell(state, x, told)
            x, state = opt.ask(
                jax.random.fold_in(k_loop, i) if getattr(opt, "uses_key", True) else k_loop, state, following
            )
    wall_s = time.perf_counter() - t0
    return _result(xs, ys, wall_s, 0.0, "host")
