"""CMA-ES through pycma (the reference implementation, wrapped behind init/ask/tell).

pycma runs on the host, so this optimizer is not jit-able: `maximize` drives it from Python. It
searches the unit cube (σ₀ in those units) with pycma's own bound handling, and minimises `−f`.
Proposals are handed out from whole pycma generations, so any batch size works: a generation is
told back to pycma once all its members have values.
"""
from __future__ import annotations

import dataclasses

import cma
import jax
import numpy as np

from gtamp_jax.spaces import Box

__all__ = ["CMAES", "CMAESState"]


class CMAESState:
    """pycma's mutable strategy and the generations being handed out (host state, not a pytree)."""

    def __init__(self, es: cma.CMAEvolutionStrategy):
        self.es = es
        self.generations: list[tuple[list[np.ndarray], list[float | None]]] = []
        self.queue: list[tuple[int, int]] = []  # (generation, member) not yet handed out
        self.asked: list[tuple[int, int]] = []  # handed out by the last ask, in order
        self.first = 0  # index of the oldest generation not yet told to pycma


@dataclasses.dataclass(frozen=True)
class CMAES:
    space: Box
    sigma0: float = 0.3
    popsize: int | None = None

    jittable = False

    def __post_init__(self):
        if not (isinstance(self.sigma0, (int, float)) and self.sigma0 > 0):
            raise ValueError(f"CMAES: sigma0 must be > 0, got {self.sigma0!r}")
        if self.popsize is not None and (not isinstance(self.popsize, int) or self.popsize < 2):
            raise ValueError(f"CMAES: popsize must be an integer >= 2, got {self.popsize!r}")

    def init(self, key: jax.Array) -> CMAESState:
        seed = int(jax.random.randint(key, (), 1, 2**31 - 1))
        rng = np.random.default_rng(seed)
        opts = {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9, "verb_log": 0, "verb_disp": 0,
                "tolfun": 0, "tolx": 0, "tolfunhist": 0, "tolstagnation": np.inf}
        if self.popsize is not None:
            opts["popsize"] = self.popsize
        return CMAESState(cma.CMAEvolutionStrategy(rng.uniform(0.25, 0.75, self.space.dim), self.sigma0, opts))

    def ask(self, key: jax.Array, state: CMAESState, n: int) -> tuple[np.ndarray, CMAESState]:
        """`n` points `[n, d]` from the current pycma generation, drawing the next one as needed."""
        del key
        while len(state.queue) < n:
            members = [np.asarray(u) for u in state.es.ask()]
            g = state.first + len(state.generations)
            state.generations.append((members, [None] * len(members)))
            state.queue.extend((g, i) for i in range(len(members)))
        state.asked, state.queue = state.queue[:n], state.queue[n:]
        units = np.stack([state.generations[g - state.first][0][i] for g, i in state.asked])
        return self.space.lo + units * (self.space.hi - self.space.lo), state

    def tell(self, state: CMAESState, x: np.ndarray, y: np.ndarray) -> CMAESState:
        """Record `y` for the last ask; every generation now complete is told to pycma, oldest first."""
        for (g, i), value in zip(state.asked, np.asarray(y, dtype=np.float64).tolist()):
            state.generations[g - state.first][1][i] = value
        state.asked = []
        while state.generations and all(v is not None for v in state.generations[0][1]):
            members, values = state.generations.pop(0)
            scores = np.asarray(values)
            finite = np.isfinite(scores)
            worst = float(np.max(-scores[finite])) if finite.any() else 0.0
            state.es.tell(members, np.where(finite, -scores, worst + 1.0 + abs(worst)).tolist())
            state.first += 1
        return state
