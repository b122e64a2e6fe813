"""CMA-ES through pycma (the reference implementation, wrapped behind init/ask/tell).

pycma runs on the host, so this optimizer is not jit-able: `maximize` drives it from Python. It
searches the unit cube (σ₀ in those units) with pycma's own bound handling, and minimises `−f`.
pycma takes a generation back only whole, so asks are cut from one generation at a time; unless
`popsize` is given, the first ask sets it to pycma's default rounded up to a multiple of its `n`.
"""

from __future__ import annotations

import dataclasses
import math

import cma
import jax
import numpy as np

from gtamp_jax.spaces import Box

__all__ = ["CMAES", "CMAESState"]


class CMAESState:
    """pycma's mutable strategy and the generation being handed out (host state, not a pytree)."""

    def __init__(self, seed: int):
        self.seed = seed
        self.es: cma.CMAEvolutionStrategy | None = None
        self.members: list[np.ndarray] = []  # the current generation, in the unit cube
        self.values: list[float] = []  # values told so far for it, in order
        self.handed = 0  # members handed out so far
        self.generations_told = 0


@dataclasses.dataclass(frozen=True)
class CMAES:
    space: Box
    sigma0: float = 0.3  # initial step size in unit-cube units
    popsize: int | None = None  # pycma's population (default: its own, rounded up to the ask size)

    jittable = False
    uses_key = False  # pycma draws from its own generator, seeded at init

    def __post_init__(self):
        if not (isinstance(self.sigma0, (int, float)) and self.sigma0 > 0):
            raise ValueError(f"CMAES: sigma0 must be > 0, got {self.sigma0!r}")
        if self.popsize is not None and (not isinstance(self.popsize, int) or self.popsize < 2):
            raise ValueError(f"CMAES: popsize must be an integer >= 2, got {self.popsize!r}")

    def init(self, key: jax.Array) -> CMAESState:
        return CMAESState(int(jax.random.randint(key, (), 1, 2**31 - 1)))

    def _start(self, state: CMAESState, n: int) -> cma.CMAEvolutionStrategy:
        default = 4 + int(3 * math.log(self.space.dim))
        popsize = self.popsize or n * math.ceil(max(default, 2) / n)
        opts = {
            "bounds": [0.0, 1.0],
            "seed": state.seed,
            "popsize": popsize,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "tolfun": 0,
            "tolx": 0,
            "tolfunhist": 0,
            "tolstagnation": math.inf,
        }
        x0 = np.random.default_rng(state.seed).uniform(0.25, 0.75, self.space.dim)
        state.es = cma.CMAEvolutionStrategy(x0, self.sigma0, opts)
        return state.es

    def ask(self, key: jax.Array, state: CMAESState, n: int) -> tuple[np.ndarray, CMAESState]:
        """`n` points `[n, d]` of the current pycma generation (a new one once the last is told)."""
        del key
        es = state.es if state.es is not None else self._start(state, n)
        if state.handed == len(state.members):
            if len(state.values) < len(state.members):
                raise ValueError("CMAES.ask: tell the previous proposals before asking for more")
            state.members, state.values, state.handed = [np.asarray(u) for u in es.ask()], [], 0
        if state.handed + n > len(state.members):
            raise ValueError(
                f"CMAES.ask: n={n} crosses a generation of {len(state.members)}; use a popsize that is a multiple of n"
            )
        units = np.stack(state.members[state.handed : state.handed + n])
        state.handed += n
        return self.space.lo + units * (self.space.hi - self.space.lo), state

    def tell(self, state: CMAESState, x: np.ndarray, y: np.ndarray) -> CMAESState:
        """Record `y` for the last ask; a generation with all its values goes back to pycma."""
        if state.es is None:
            raise ValueError("CMAES.tell: ask for proposals before telling their values")
        state.values.extend(np.asarray(y, dtype=np.float64).tolist())
        if len(state.values) == len(state.members) == state.handed:
            scores = np.asarray(state.values)
            finite = np.isfinite(scores)
            worst = float(np.max(-scores[finite])) if finite.any() else 0.0
            state.es.tell(state.members, np.where(finite, -scores, worst + 1.0 + abs(worst)).tolist())
            state.generations_told += 1
            state.members, state.values, state.handed = [], [], 0
        return state
