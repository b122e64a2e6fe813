"""Checks of a config's fields at the boundary, one message per kind of field, so that the planners and
the experiment configs say the same thing about the same mistake: `owner: name must be …, got value`,
or, where `owner` is a config's dotted key (ends with ".", or "" at the top), `owner.name: must be …, got
value`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["choice", "file_name", "flag", "integer", "number"]


def _wrong(owner: str, name: str, text: str) -> ValueError:
    dotted = not owner or owner.endswith(".")
    return ValueError(f"{owner}{name}: {text}" if dotted else f"{owner}: {name} {text}")


def integer(owner: str, config: Any, names: Sequence[str], least: int, note: str = "", label: str = "") -> None:
    """Each of `names` an int (not a bool) of at least `least`; `note` follows the bound, e.g. " (0: off)";
    `label`: the name the message gives a single field (its flat name, `gtamp_jax.parts`)."""
    for name in names:
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise _wrong(owner, label or name, f"must be an integer >= {least}{note}, got {value!r}")


def number(value: Any) -> bool:
    """A finite int or float (a bool is neither)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def choice(owner: str, config: Any, name: str, allowed: Sequence[str], label: str = "") -> None:
    """`name` one of `allowed`: "must be 'a', 'b' or 'c'"; `label` as in `integer`."""
    value = getattr(config, name)
    if value not in allowed:
        quoted = [repr(a) for a in allowed]
        listed = quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"
        raise _wrong(owner, label or name, f"must be {listed}, got {value!r}")


def flag(owner: str, config: Any, names: Sequence[str]) -> None:
    """Each of `names` a bool."""
    for name in names:
        value = getattr(config, name)
        if not isinstance(value, bool):
            raise _wrong(owner, name, f"must be true or false, got {value!r}")


def file_name(owner: str, config: Any, name: str) -> None:
    """`name` a non-empty file name (no folder in it): what names a results folder."""
    value = getattr(config, name)
    if not isinstance(value, str) or not value or "/" in value:
        raise _wrong(owner, name, f"must be a non-empty file name, got {value!r}")
