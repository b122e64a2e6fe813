"""The parts a planner is made of, each a small config that checks itself: what a node proposes
(`Proposal`), when it widens (`Widening`), how κ are chosen and valued (`Selection`), how a simulation
grows the tree (`Expansion`), when the root moves (`RootSwitch`), when a node is given up (`DeadEnds`)
and how learned models join in (`Learned`). VOOT holds all seven and sequence search the proposal and
the dead ends; a preset is a composition of them (`voot.PRESETS`).

Every field also has a flat name, the one a config's `options` and `search(**overrides)` use (`FLAT`):
a part's field keeps its name there except a part's kind (`proposer`, `widening`, `expansion`) and the
dead ends' (`dead_end`, `dead_end_scale`). Messages name a field by its flat name.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Literal, Self

from gtamp_jax import fields, names

__all__ = [
    "Composed",
    "DeadEnds",
    "Expansion",
    "Learned",
    "Proposal",
    "RootSwitch",
    "Selection",
    "Widening",
    "flat_names",
    "options",
    "set_flat",
    "unread",
]

MAX_LEVELS = 16  # VOO's deepest in-cell level (`VOO.max_levels`)


def _unused(owner: str, part: Any, names: dict[str, str], context: str) -> None:
    """A field changed from its part's default where the part never reads it is a mistake."""
    default = type(part)()
    for name, where in names.items():
        if getattr(part, name) != getattr(default, name):
            shown = RENAMED.get((type(part).__name__, name), name)
            value = getattr(part, name)
            raise ValueError(
                f"{owner}: {shown}={value!r} has no effect with {context} (it is used with {where}); drop it"
            )


@dataclasses.dataclass(frozen=True)
class Proposal:
    """What a node proposes: `kind` (flat name `proposer`) "voo", "uniform" (PW-UCT), "doo" or
    "randdoo" (DOOT, RandDOOT). VOO draws uniformly with probability `omega`, else in the best κ's
    Voronoi cell (`form` "sampling"), or in the cell of the best value + `lam`·radius ("optimistic";
    DOO weighs cell size by `lam` too); `first_level` is its widest in-cell level (0 the whole cell,
    1 at most e⁻¹ of the box from the best κ, as the reference); `omega_decay` > 0 lets ω fall from 1
    at a node's first κ to `omega` at its `omega_decay`-th; `restart` > 0 makes a node whose
    infeasible best has not risen over its last `restart` κ forget them and draw uniformly again."""

    kind: Literal["voo", "uniform", "doo", "randdoo"] = "voo"
    omega: float = 0.1  # the probability of a uniform κ; 0.1 of {0.3, 0.2, 0.1, 0.05} on the planning tuning seeds
    form: Literal["sampling", "optimistic"] = "sampling"
    lam: float = 0.5
    first_level: int = 1
    omega_decay: int = 0
    restart: int = 200

    def validate(self, owner: str) -> None:
        fields.choice(owner, self, "kind", ("voo", "uniform", "doo", "randdoo"), label="proposer")
        fields.choice(owner, self, "form", ("sampling", "optimistic"))
        fields.integer(owner, self, ("first_level", "omega_decay", "restart"), 0)
        if self.first_level > MAX_LEVELS:
            raise ValueError(
                f"{owner}: first_level must be in [0, {MAX_LEVELS}] (VOO's max_levels), got {self.first_level!r}"
            )
        if not (fields.number(self.omega) and 0.0 <= self.omega <= 1.0):
            raise ValueError(f"{owner}: omega must be a probability in [0, 1], got {self.omega!r}")
        if not (fields.number(self.lam) and self.lam >= 0):
            raise ValueError(f"{owner}: lam must be a finite number >= 0, got {self.lam!r}")
        unused = {}
        if self.kind != "voo":
            unused = {k: "proposer='voo'" for k in ("omega", "omega_decay", "form", "first_level", "restart")}
        if self.kind == "uniform" or (self.kind == "voo" and self.form == "sampling"):
            unused["lam"] = "proposer 'doo' or 'randdoo', or form='optimistic'"
        _unused(owner, self, unused, f"proposer={self.kind!r} and form={self.form!r}")


@dataclasses.dataclass(frozen=True)
class Widening:
    """When a node adds a κ: `kind` (flat name `widening`) "seed" while `|A(s)| ≤ delta·N(s)^alpha`
    (progressive widening; alpha = 1 is Algorithm 2, 0.5 lets every node keep widening), or
    "reevaluate", the reference's rule: after a new κ, `w·decay^depth` re-evaluations before the next
    (at once while the newest is infeasible). `max_width` > 0 caps a node's κ once one is feasible.
    `widen_last`: a walk that would evaluate nothing new widens a node it passed instead — its last
    (`widen_at` "last"), or with seed widening and `widen_at` "spread" the node of its path furthest
    behind its allowance once another lane of the batch widens that last node."""

    kind: Literal["seed", "reevaluate"] = "seed"
    delta: float = 1.0  # seed widening: a node adds a κ while |A(s)| ≤ δ·N(s)^α
    alpha: float = 0.5  # seed widening's exponent α
    w: float = 5.0  # reevaluate widening: re-evaluations w·decay^depth of a node's κ before it samples again
    decay: float = 0.9  # reevaluate widening: per-depth factor of w
    max_width: int = 0
    widen_last: bool = True
    widen_at: Literal["last", "spread"] = "spread"

    def validate(self, owner: str) -> None:
        fields.choice(owner, self, "kind", ("seed", "reevaluate"), label="widening")
        fields.choice(owner, self, "widen_at", ("last", "spread"))
        fields.integer(owner, self, ("max_width",), 0)
        fields.flag(owner, self, ("widen_last",))
        if not self.delta > 0 or not 0 < self.alpha <= 1:
            raise ValueError(
                f"{owner}: delta must be > 0 and alpha in (0, 1], got delta={self.delta!r}, alpha={self.alpha!r}"
            )
        if not self.w >= 0 or not 0 < self.decay <= 1:
            raise ValueError(f"{owner}: w must be >= 0 and decay in (0, 1], got w={self.w!r}, decay={self.decay!r}")
        unused = (
            {"w": "widening='reevaluate'", "decay": "widening='reevaluate'"}
            if self.kind == "seed"
            else {"delta": "widening='seed'", "alpha": "widening='seed'", "widen_at": "widening='seed'"}
        )
        if not self.widen_last:
            unused["widen_at"] = "widen_last=True"
        _unused(owner, self, unused, f"widening={self.kind!r}")


@dataclasses.dataclass(frozen=True)
class Selection:
    """How a node chooses among its κ and values them: UCB weight `c` (0 greedy), `backup` "max"
    (deterministic problems, the reference's) or "mean" (Algorithm 2), and `virtual_loss`: the j-th
    lane of a batch through an edge sees its Q lowered by virtual_loss·j/(N + j)."""

    c: float = 0.0
    backup: Literal["max", "mean"] = "max"
    virtual_loss: float = 1.0

    def validate(self, owner: str) -> None:
        fields.choice(owner, self, "backup", ("max", "mean"))
        if not self.c >= 0 or not self.virtual_loss >= 0:
            raise ValueError(f"{owner}: c and virtual_loss must be >= 0, got {self.c!r}, {self.virtual_loss!r}")


@dataclasses.dataclass(frozen=True)
class Expansion:
    """How a simulation grows the tree: `kind` (flat name `expansion`) "single" adds one κ and values
    the fresh node by its leaf value, "chain" (Algorithm 2) widens every fresh node down to a dead end,
    a goal or the depth limit. `graft`: a fresh node continues with the best plan's κ below it until
    one fails. `attempts`: candidates screened (`problem.screen`) per new κ, part by part. `max_depth`
    (0: the horizon) and `rollout` steps of uniform κ as the leaf value below it, stepped through
    `problem.estimated()` with `rollout_motion` "estimated" (motions scored, not planned)."""

    kind: Literal["chain", "single"] = "single"
    graft: bool = True
    attempts: int = 1
    max_depth: int = 0
    rollout: int = 0
    rollout_motion: Literal["checked", "estimated"] = "checked"

    def validate(self, owner: str) -> None:
        fields.choice(owner, self, "kind", ("chain", "single"), label="expansion")
        fields.choice(owner, self, "rollout_motion", ("checked", "estimated"))
        fields.integer(owner, self, ("attempts",), 1)
        fields.integer(owner, self, ("max_depth", "rollout"), 0)
        fields.flag(owner, self, ("graft",))
        if self.rollout_motion == "estimated" and not self.rollout:
            raise ValueError(f"{owner}: rollout_motion='estimated' applies to roll-outs; set rollout >= 1 steps")


@dataclasses.dataclass(frozen=True)
class RootSwitch:
    """The reference's root switching: once the root holds `n_switch` feasible κ (0: never) it moves
    to its best child; `n_back` > 0 hands a root that has gone `n_back` simulations without the best
    return rising back to its parent, closing the edge into it (each further stall one level more)."""

    n_switch: int = 0
    n_back: int = 0

    def validate(self, owner: str) -> None:
        fields.integer(owner, self, ("n_switch", "n_back"), 0)
        if self.n_back and not self.n_switch:
            raise ValueError(f"{owner}: n_back={self.n_back} undoes root switches and needs n_switch >= 1")


@dataclasses.dataclass(frozen=True)
class DeadEnds:
    """When a node (VOOT, with max backup) or a prefix (sequence search) that has tried only infeasible
    κ is given up and revalued by its best κ: after `after` of them (flat name `dead_end`, 0: off), and
    at least `scale` (flat `dead_end_scale`, 0: off) times the mean tries this search's nodes needed
    for their first feasible κ — where live nodes need hundreds of tries (Shekel) a fixed count would
    give them up."""

    after: int = 0
    scale: float = 0.0

    def validate(self, owner: str, default: DeadEnds | None = None) -> None:
        """`default`: the planner's own dead ends, whose `scale` stands unread while `after` is 0."""
        fields.integer(owner, self, ("after",), 0, " (0: off)", label="dead_end")
        if not (fields.number(self.scale) and self.scale >= 0):
            raise ValueError(f"{owner}: dead_end_scale must be a number >= 0, got {self.scale!r}")
        if not self.after and self.scale != (default or DeadEnds()).scale:
            raise ValueError(
                f"{owner}: dead_end_scale={self.scale!r} has no effect with dead_end=0 (dead ends off); "
                "set dead_end >= 1 or drop it"
            )


@dataclasses.dataclass(frozen=True)
class Learned:
    """Learned guides (`docs/learning.md`): each new κ is the proposal's with probability `p`, else the
    guide's; a prior starts each new edge's Q at Q_α and backs up `(1 − q)·Q_α + q·Q_MC`, q = `q_blend`
    (`q_schedule` "visits": rising from it to 1 with visits). `sampler` and `q_model`: checkpoint paths
    that load them."""

    p: float = 1.0
    q_blend: float = 1.0
    q_schedule: Literal["constant", "visits"] = "constant"
    sampler: str = ""
    q_model: str = ""

    def validate(self, owner: str) -> None:
        fields.choice(owner, self, "q_schedule", ("constant", "visits"))
        if not 0.0 <= self.p <= 1.0 or not 0.0 <= self.q_blend <= 1.0:
            raise ValueError(f"{owner}: p and q_blend must be in [0, 1], got p={self.p!r}, q_blend={self.q_blend!r}")


class Composed:
    """What a planner's config of parts can do with flat names: build from them (`of`), set them
    (`replace`) and give back those that differ from its defaults (`options`); `OWNER` names the planner
    in messages."""

    OWNER: ClassVar[str] = ""

    @classmethod
    def of(cls, **options: Any) -> Self:
        """The default config with `options` set by their flat names (or parts by theirs)."""
        return set_flat(cls(), options, cls.OWNER)

    def replace(self, **options: Any) -> Self:
        """This config with `options` set by their flat names (or parts by theirs)."""
        return set_flat(self, options, self.OWNER)

    def options(self) -> dict[str, Any]:
        """Its flat options that differ from the defaults (what a config's `options` would say)."""
        return options(self)


RENAMED = {  # a part's field whose flat name differs: (part, field) -> flat name
    ("Proposal", "kind"): "proposer",
    ("Widening", "kind"): "widening",
    ("Expansion", "kind"): "expansion",
    ("DeadEnds", "after"): "dead_end",
    ("DeadEnds", "scale"): "dead_end_scale",
}


def flat_names(config: Any) -> dict[str, tuple[str | None, str]]:
    """Every flat name of `config` (a planner's config of parts): flat name -> (part attribute or None
    for a top-level field, field); a planner's `UNREAD` proposal fields have none."""
    out: dict[str, tuple[str | None, str]] = {}
    unread = getattr(config, "UNREAD", ())
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            for g in dataclasses.fields(value):
                if not (isinstance(value, Proposal) and g.name in unread):
                    out[RENAMED.get((type(value).__name__, g.name), g.name)] = (f.name, g.name)
        else:
            out[f.name] = (None, f.name)
    return out


def unread(owner: str, proposal: Proposal, names: tuple[str, ...], planner: str) -> None:
    """A proposal field `planner` never reads, changed from its default, is a mistake."""
    _unused(owner, proposal, dict.fromkeys(names, "VOOT"), planner)


def set_flat(config: Any, values: dict[str, Any], where: str) -> Any:
    """`config` with `values` set: each a flat name (`omega=0.3`) or a part attribute given a part
    (`proposal=Proposal(...)`); an unknown name raises a TypeError from `where` naming the nearest."""
    known = flat_names(config)
    parts = {f.name for f in dataclasses.fields(config) if dataclasses.is_dataclass(getattr(config, f.name))}
    top: dict[str, Any] = {}
    inner: dict[str, dict[str, Any]] = {}
    for name, value in values.items():
        if name in parts and isinstance(value, type(getattr(config, name))):
            top[name] = value
        elif name in known:
            part, field = known[name]
            if part is None:
                top[field] = value
            else:
                inner.setdefault(part, {})[field] = value
        else:
            raise TypeError(f"{where}: unknown option {name!r}{names.suggestion(name, [*known, *sorted(parts)])}")
    for part, changes in inner.items():
        top[part] = dataclasses.replace(top.get(part, getattr(config, part)), **changes)
    return dataclasses.replace(config, **top)


def options(config: Any) -> dict[str, Any]:
    """The flat names of `config` whose values differ from its type's defaults: what a config file's
    `options` would write for it (`set_flat(type(config)(), options(config))` is `config`)."""
    default = type(config)()
    out = {}
    for name, (part, field) in flat_names(config).items():
        value = getattr(getattr(config, part) if part else config, field)
        if value != getattr(getattr(default, part) if part else default, field):
            out[name] = value
    return out
