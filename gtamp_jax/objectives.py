"""Benchmark objectives in maximised form, with the bounds the VOOT reference uses.

Each function maps `[n, d] -> [n]` in pure JAX (vectorised, jit-able) and works in any dimension.
All except Shekel have their maximum 0 at a known point; Shekel is a fixed, seeded instance per
dimension (10 narrow peaks, as in the reference's DEAP-based instance), a needle-in-a-haystack test.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.spaces import Box

__all__ = ["Objective", "get", "names", "griewank", "rastrigin", "rosenbrock", "ackley", "schwefel", "shekel"]

SHEKEL_PEAKS = 10


def griewank(x: jax.Array) -> jax.Array:
    i = jnp.arange(1, x.shape[-1] + 1, dtype=x.dtype)
    return -(1.0 + jnp.sum(x**2, -1) / 4000.0 - jnp.prod(jnp.cos(x / jnp.sqrt(i)), -1))


def rastrigin(x: jax.Array) -> jax.Array:
    return -(10.0 * x.shape[-1] + jnp.sum(x**2 - 10.0 * jnp.cos(2 * jnp.pi * x), -1))


def rosenbrock(x: jax.Array) -> jax.Array:
    return -jnp.sum(100.0 * (x[..., 1:] - x[..., :-1] ** 2) ** 2 + (1.0 - x[..., :-1]) ** 2, -1)


def ackley(x: jax.Array) -> jax.Array:
    d = x.shape[-1]
    a = -20.0 * jnp.exp(-0.2 * jnp.sqrt(jnp.sum(x**2, -1) / d))
    b = -jnp.exp(jnp.sum(jnp.cos(2 * jnp.pi * x), -1) / d)
    return -(a + b + 20.0 + jnp.e)


def schwefel(x: jax.Array) -> jax.Array:
    return -(418.9828872724339 * x.shape[-1] - jnp.sum(x * jnp.sin(jnp.sqrt(jnp.abs(x))), -1))


def shekel_instance(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Peak centres `[10, dim]` and widths `[10]` of the seeded Shekel instance for `dim`."""
    rng = np.random.default_rng(1000 + dim)
    centres = rng.uniform(-400.0, 400.0, (SHEKEL_PEAKS, dim))
    widths = rng.uniform(1.0, 2.5, SHEKEL_PEAKS)
    return centres, widths


def shekel(x: jax.Array) -> jax.Array:
    centres, widths = shekel_instance(x.shape[-1])
    sq = jnp.sum((x[..., None, :] - jnp.asarray(centres, x.dtype)) ** 2, -1)
    return jnp.sum(1.0 / (jnp.asarray(widths, x.dtype) + sq), -1)


@dataclasses.dataclass(frozen=True)
class Objective:
    """A named benchmark: the function, its box and its known maximum."""

    name: str
    fn: Callable[[jax.Array], jax.Array]
    space: Box
    maximum: float


_BOUNDS = {
    "griewank": (600.0, griewank),
    "rastrigin": (5.12, rastrigin),
    "rosenbrock": (100.0, rosenbrock),
    "ackley": (30.0, ackley),
    "schwefel": (500.0, schwefel),
    "shekel": (500.0, shekel),
}


def names() -> tuple[str, ...]:
    return tuple(_BOUNDS)


def get(name: str, dim: int) -> Objective:
    """The objective `name` in `dim` dimensions with the reference's bounds — the same object (and so the
    same jitted function, compiled once by every loop that runs it) each time it is asked for."""
    if name not in _BOUNDS:
        raise ValueError(f"objective: unknown name {name!r}; choose one of {', '.join(_BOUNDS)}")
    if not isinstance(dim, (int, np.integer)) or isinstance(dim, bool) or dim < 1:
        raise ValueError(f"objective: dim must be an integer >= 1, got {dim!r}")
    if name == "rosenbrock" and dim < 2:
        raise ValueError("objective: rosenbrock needs dim >= 2")
    return _made(name, int(dim))


@functools.cache
def _made(name: str, dim: int) -> Objective:
    bound, fn = _BOUNDS[name]
    space = Box([-bound] * dim, [bound] * dim)
    if name == "shekel":
        centres, widths = shekel_instance(dim)
        maximum = float(np.max(np.sum(1.0 / (widths + np.sum((centres[:, None] - centres[None]) ** 2, -1)), -1)))
    else:
        maximum = 0.0
    return Objective(name=name, fn=jax.jit(fn), space=space, maximum=maximum)
