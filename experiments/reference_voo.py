"""A NumPy VOO that samples the way the original implementation does: one candidate at a time.

Each proposal is uniform with probability ω; otherwise candidates `b + U(lo − b, hi − b)·e^-k` are
drawn for k = 1, 2, … until one is closer to the best point `b` than to every evaluated point (at
most `max_tries`, then the candidate closest to `b`). It is the yardstick for the JAX VOO: the
benchmark times it side by side, and a test compares the two samplers' distributions.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def propose(
    rng: np.random.Generator,
    lo: np.ndarray,
    hi: np.ndarray,
    points: np.ndarray,
    values: np.ndarray,
    omega: float,
    max_tries: int = 100,
) -> np.ndarray:
    """One proposal `[d]` given the evaluated `points [t, d]` and `values [t]`."""
    if len(points) == 0 or rng.random() < omega:
        return rng.uniform(lo, hi)
    b = points[int(np.argmax(values))]
    closest, closest_dist = b, np.inf
    for k in range(1, max_tries + 1):
        x = b + rng.uniform(lo - b, hi - b) / np.exp(k)
        to_best = np.linalg.norm(x - b)
        if np.all(to_best <= np.linalg.norm(points - x, axis=1)):
            return x
        if to_best < closest_dist:
            closest, closest_dist = x, to_best
    return closest


def maximize(f: Callable[[np.ndarray], float], lo, hi, budget: int, omega: float = 0.001, seed: int = 0):
    """Sequential VOO on a scalar objective; returns (best value, history `[budget]`, wall seconds)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    points, values = np.zeros((0, lo.size)), np.zeros(0)
    start = time.perf_counter()
    for _ in range(budget):
        x = propose(rng, lo, hi, points, values, omega)
        y = float(f(x))
        points, values = np.vstack([points, x]), np.append(values, y if np.isfinite(y) else -np.inf)
    wall = time.perf_counter() - start
    return float(np.max(values)), np.maximum.accumulate(values), wall
