"""Compiles counted from JAX's own events, and JAX's persistent compilation cache.

A search that meets a new array shape traces, lowers and compiles a program; JAX reports each step as
a timed event (`jax.monitoring`), and a program read back from the persistent cache as a cache hit.
`counting()` gathers those events while a block runs, so that results can say how many programs a
search compiled and how long that took, apart from its search seconds. `use_persistent_cache` points
JAX at an on-disk cache, so that a later process reads compiled programs instead of compiling them;
the command line and the benchmarks turn it on (the library never does by itself).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import threading
from collections.abc import Iterator

import jax
from jax import monitoring
from jax.experimental.compilation_cache import compilation_cache

__all__ = ["DEFAULT_CACHE", "Compiles", "cache_dir", "counting", "use_persistent_cache"]

DEFAULT_CACHE = "~/.cache/gtamp-jax/xla"  # where the cache lives unless $GTAMP_JAX_CACHE or a config says
COMPILE = "/jax/core/compile/backend_compile_duration"  # one per program: an XLA compile, or a cache read
STAGES = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration", COMPILE)
CACHE_HIT = "/jax/compilation_cache/cache_hits"


@dataclasses.dataclass(eq=False)  # counters are told apart by identity
class Compiles:
    """What JAX compiled while a `counting()` block ran: `programs` built (compiled, or read from the
    persistent cache: `cache_hits` of them), and the seconds of tracing, lowering and compiling."""

    programs: int = 0
    cache_hits: int = 0
    seconds: float = 0.0
    names: list[str] = dataclasses.field(default_factory=list)  # each program's function, in order

    @property
    def compiled(self) -> int:
        """Programs XLA compiled (not read back from the persistent cache)."""
        return self.programs - self.cache_hits


_open: list[Compiles] = []
_lock = threading.Lock()


def _duration(event: str, duration_secs: float, **kwargs: str | int) -> None:
    if event not in STAGES:
        return
    with _lock:
        for c in _open:
            c.seconds += duration_secs
            if event == COMPILE:
                c.programs += 1
                c.names.append(str(kwargs.get("fun_name", "")))


def _event(event: str, **kwargs: str | int) -> None:
    if event == CACHE_HIT:
        with _lock:
            for c in _open:
                c.cache_hits += 1


monitoring.register_event_duration_secs_listener(_duration)
monitoring.register_event_listener(_event)


@contextlib.contextmanager
def counting() -> Iterator[Compiles]:
    """`with counting() as c:` — `c` gathers every compile in the block (blocks may nest)."""
    c = Compiles()
    with _lock:
        _open.append(c)
    try:
        yield c
    finally:
        with _lock:
            _open.remove(c)


def cache_dir(setting: str = "") -> str | None:
    """The persistent cache's folder for a config's `compile_cache` setting: a path; "off" for none; ""
    for `$GTAMP_JAX_CACHE` (itself a path or "off") or, without it, `DEFAULT_CACHE`."""
    value = setting or os.environ.get("GTAMP_JAX_CACHE", "") or DEFAULT_CACHE
    return None if value.strip().lower() in ("off", "0", "none", "false") else os.path.expanduser(value)


def use_persistent_cache(setting: str = "") -> str | None:
    """Point JAX's persistent compilation cache at `cache_dir(setting)` (every program, however quick to
    compile), or leave it off; returns the folder in use (None: off). Called once per process, before
    its first compile, by the command line and the benchmark workers."""
    folder = cache_dir(setting)
    if folder is None:
        return None
    os.makedirs(folder, exist_ok=True)
    if jax.config.jax_compilation_cache_dir != folder:  # pyright: ignore[reportAttributeAccessIssue]
        jax.config.update("jax_compilation_cache_dir", folder)
        compilation_cache.reset_cache()  # JAX decides whether to use a cache at its first compile
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder
