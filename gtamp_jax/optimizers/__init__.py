"""Black-box optimizers behind one `init / ask / tell` interface.

Every optimizer is a frozen object built from a `Box` and options; `init(key) -> state`,
`ask(key, state, n) -> (x [n, d], state)`, `tell(state, x, y) -> state`. Those with
`jittable = True` are pure JAX and run inside one jitted loop; the rest (pycma) run on the host.
One with `uses_key = False` (pycma, which draws from its own seeded generator) ignores ask's key, so
the host loop hands it the same key rather than deriving one per iteration (a JAX call each).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from gtamp_jax.optimizers.cmaes import CMAES
from gtamp_jax.optimizers.doo import DOO
from gtamp_jax.optimizers.gpucb import GPUCB
from gtamp_jax.optimizers.soo import SOO
from gtamp_jax.optimizers.uniform import Uniform
from gtamp_jax.spaces import Box
from gtamp_jax.voo import VOO

__all__ = ["CMAES", "DOO", "GPUCB", "SOO", "Uniform", "METHODS", "make"]

METHODS: dict[str, type] = {"voo": VOO, "uniform": Uniform, "doo": DOO, "soo": SOO, "gpucb": GPUCB, "cmaes": CMAES}


def options_of(method: str) -> tuple[str, ...]:
    """Option names `method` accepts (its constructor fields, less the space and capacity)."""
    cls = METHODS[method]
    return tuple(f.name for f in dataclasses.fields(cls) if f.name not in ("space", "capacity"))


def make(method: str, space: Box, budget: int, **options: Any) -> Any:
    """The optimizer `method` over `space`, its archive sized for `budget` evaluations."""
    if method not in METHODS:
        raise ValueError(f"method: unknown {method!r}; choose one of {', '.join(METHODS)}")
    allowed = options_of(method)
    for name in options:
        if name not in allowed:
            raise ValueError(f"{method}: unknown option {name!r}; allowed: {', '.join(allowed) or 'none'}")
    cls = METHODS[method]
    fields = {f.name for f in dataclasses.fields(cls)}
    if "capacity" in fields:
        options["capacity"] = 2 * budget + 4 if cls in (DOO, SOO) else budget
    return cls(space, **options)
