"""Checks of a config's fields at the boundary, one message per kind of field, so that both planners
say the same thing about the same mistake: `owner: name must be …, got value`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["choice", "flag", "integer", "number"]


def integer(owner: str, config: Any, names: Sequence[str], least: int, note: str = "", label: str = "") -> None:
    """Each of `names` an int (not a bool) of at least `least`; `note` follows the bound, e.g. " (0: off)";
    `label`: the name the message gives a single field (its flat name, `gtamp_jax.parts`)."""
    for name in names:
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{owner}: {label or name} must be an integer >= {least}{note}, got {value!r}")


def number(value: Any) -> bool:
    """A finite int or float (a bool is neither)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def choice(owner: str, config: Any, name: str, allowed: Sequence[str], label: str = "") -> None:
    """`name` one of `allowed`: "must be 'a', 'b' or 'c'"; `label` as in `integer`."""
    value = getattr(config, name)
    if value not in allowed:
        quoted = [repr(a) for a in allowed]
        listed = quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"
        raise ValueError(f"{owner}: {label or name} must be {listed}, got {value!r}")


def flag(owner: str, config: Any, names: Sequence[str]) -> None:
    """Each of `names` a bool."""
    for name in names:
        value = getattr(config, name)
        if not isinstance(value, bool):
            raise ValueError(f"{owner}: {name} must be true or false, got {value!r}")
