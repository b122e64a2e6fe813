"""The `[problem]` table of a planning or training config, one schema per domain: `domain` picks it
(`DOMAINS`), so a key that belongs to another domain is an unknown key, answered with this domain's
keys only. `problem_config(domain=…, **keys)` builds one in code."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, ClassVar, Literal

from experiments.config import ConfigError
from gtamp_jax import fields, names

__all__ = [
    "DOMAINS",
    "FetchingConfig",
    "GTAMPConfig",
    "PackingConfig",
    "ProblemConfig",
    "SpecConfig",
    "SyntheticConfig",
    "TrackingConfig",
    "problem_config",
]


@dataclasses.dataclass(frozen=True)
class ProblemConfig:
    """What every domain's schema has: a `domain`, `make()` (the problem), `resolved()` (the keys it
    read, as a results row records them) and a `title`."""

    INSTANCED: ClassVar[bool] = False  # whether `instance` picks a seeded variant

    domain: str = ""  # which domain's schema the table follows (`DOMAINS`)

    @classmethod
    def schema_for(cls, data: Any, key: str) -> type:
        """The schema of the table `data` at `key`, by its `domain`."""
        domain = data.get("domain") if isinstance(data, dict) else None
        if domain is None:
            raise ConfigError(f"{key}.domain: required key is missing; domains are {', '.join(DOMAINS)}")
        if domain not in DOMAINS:
            raise ConfigError(f"{key}.domain: unknown domain {domain!r}{names.suggestion(str(domain), DOMAINS)}")
        return DOMAINS[domain]

    def make(self) -> Any:
        raise NotImplementedError

    def resolved(self) -> dict[str, Any]:
        """The keys its domain reads, with their values: what a results row records of the problem."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @property
    def title(self) -> str:
        raise NotImplementedError

    @property
    def looks_ahead(self) -> bool:
        return False

    def with_instance(self, instance: int) -> ProblemConfig:
        """The same problem's variant `instance` (domains without instances have one problem)."""
        return dataclasses.replace(self, instance=instance) if self.INSTANCED else self  # pyright: ignore[reportCallIssue]


@dataclasses.dataclass(frozen=True)
class SyntheticConfig(ProblemConfig):
    """`domain = "synthetic"`: a chain of `horizon` steps, each scored by the black-box `objective` in
    `dim` dimensions (`envs.synthetic`); `discount`: γ of the return."""

    domain: Literal["synthetic"] = "synthetic"  # pyright: ignore[reportIncompatibleVariableOverride]
    objective: str = "griewank"  # the black-box objective that scores each step (`gtamp_jax.objectives`)
    dim: int = 10  # κ dimensions per step
    horizon: int = 20  # steps of the chain
    discount: float = 1.0  # γ of the return

    def validate(self, prefix: str) -> None:
        try:
            self.make()
        except ValueError as err:
            raise ConfigError(f"{prefix}: {err}") from None

    def make(self) -> Any:
        from envs.synthetic import Synthetic

        return Synthetic(self.objective, self.dim, horizon=self.horizon, discount=self.discount)

    @property
    def title(self) -> str:
        return f"{self.objective}-{self.dim}, horizon {self.horizon}"


@dataclasses.dataclass(frozen=True)
class TrackingConfig(SyntheticConfig):
    """`domain = "tracking"`: the synthetic chain with the optimum moving with the state
    (`envs.tracking`); `instance` a seeded start state."""

    INSTANCED: ClassVar[bool] = True

    domain: Literal["tracking"] = "tracking"  # pyright: ignore[reportIncompatibleVariableOverride]
    instance: int = 0  # a seeded start state (0 the reference's)

    def make(self) -> Any:
        from envs.tracking import Tracking

        return Tracking(self.objective, self.dim, horizon=self.horizon, discount=self.discount, instance=self.instance)

    @property
    def title(self) -> str:
        return f"tracking {self.objective}-{self.dim}, horizon {self.horizon}"


@dataclasses.dataclass(frozen=True)
class WorldConfig(ProblemConfig):
    """The G-TAMP world's keys: the collision `engine` ("mujoco" or "mjx"), `settle` physics steps
    after each place and `estimate_motion` (straight-line motion costs, no motion checks)."""

    engine: str = "mujoco"  # the collision engine: "mujoco" (native, threaded) or "mjx"
    settle: int = 0  # physics steps after each place
    estimate_motion: bool = False  # straight-line motion costs, no motion checks

    def validate_world(self, prefix: str) -> None:
        fields.choice(f"{prefix}.", self, "engine", ("mujoco", "mjx"))
        fields.integer(f"{prefix}.", self, ("settle",), 0, " physics steps")

    def world(self) -> dict[str, Any]:
        return {"engine": self.engine, "settle": self.settle, "estimate_motion": self.estimate_motion}

    def load_spec(self, prefix: str, spec: str) -> Any:
        """The problem file `spec`, or a config error at `prefix.spec` saying why not."""
        from envs import spec as specs

        if not spec:
            raise ConfigError(f'{prefix}.spec: give the problem file, e.g. spec = "configs/problems/two_rooms.toml"')
        try:
            return specs.load(spec)
        except (ValueError, FileNotFoundError) as err:
            raise ConfigError(f"{prefix}.spec: {err}") from None


@dataclasses.dataclass(frozen=True)
class GTAMPConfig(WorldConfig):
    """`domain = "gtamp"`: the problem file `spec` (see configs/problems/) as one G-TAMP problem;
    `discount`: γ of the return."""

    domain: Literal["gtamp"] = "gtamp"  # pyright: ignore[reportIncompatibleVariableOverride]
    spec: str = ""  # the problem file (see configs/problems/)
    discount: float = 1.0  # γ of the return

    def validate(self, prefix: str) -> None:
        self.validate_world(prefix)
        self.load_spec(prefix, self.spec)

    def make(self) -> Any:
        from envs import gtamp, spec

        return gtamp.GTAMP(spec.load(self.spec), discount=self.discount, **self.world())

    def resolved(self) -> dict[str, Any]:
        return {"domain": self.domain, "spec": self.spec, "discount": self.discount, **self.world()}

    @property
    def title(self) -> str:
        return f"{Path(self.spec).stem} ({self.engine})"


@dataclasses.dataclass(frozen=True)
class PackingConfig(WorldConfig):
    """`domain = "packing"`: `layout` "reference" (the paper's instance, its box sizes drawn per
    `instance`) or "tight" (the 2.4 × 2.8 m room), `num_big` and `num_small` boxes, `per_node` to a node,
    `slide` (each placement pushed straight ahead until it meets a wall or a box), `lookahead` (a
    node's placements feasible only if the next box still has a placement); `discount`: γ."""

    INSTANCED: ClassVar[bool] = True

    domain: Literal["packing"] = "packing"  # pyright: ignore[reportIncompatibleVariableOverride]
    layout: Literal["reference", "tight"] = "reference"  # the paper's instance or the 2.4 × 2.8 m room
    num_big: int = 2  # big boxes
    num_small: int = 18  # small boxes
    per_node: int = 3  # boxes placed by one node's κ
    slide: bool = False  # each placement pushed straight ahead until it meets a wall or a box
    lookahead: bool = False  # a node's placements feasible only if the next box still has a placement
    instance: int = 0  # the reference layout's box sizes drawn by this seed (0 the reference's)
    discount: float = 1.0  # γ of the return

    def validate(self, prefix: str) -> None:
        self.validate_world(prefix)
        fields.integer(f"{prefix}.", self, ("num_big", "num_small"), 0)
        fields.integer(f"{prefix}.", self, ("per_node",), 1)
        if self.num_big + self.num_small < 1:
            raise ConfigError(f"{prefix}: num_big + num_small must be >= 1")

    def make(self) -> Any:
        from envs.packing import Packing

        return Packing(
            self.layout,
            self.num_big,
            self.num_small,
            self.per_node,
            instance=self.instance,
            slide=self.slide,
            lookahead=self.lookahead,
            discount=self.discount,
            **self.world(),
        )

    def resolved(self) -> dict[str, Any]:
        keys = ("layout", "num_big", "num_small", "per_node", "slide", "instance", "discount")
        out = {"domain": self.domain} | {k: getattr(self, k) for k in keys} | self.world()
        return out | ({"lookahead": True} if self.lookahead else {})

    @property
    def looks_ahead(self) -> bool:
        return self.lookahead

    @property
    def title(self) -> str:
        pushed = ", sliding placements" if self.slide else ""
        ahead = ", looking ahead" if self.lookahead else ""
        return f"packing ({self.layout}) {self.num_big} + {self.num_small} boxes{pushed}{ahead} ({self.engine})"


@dataclasses.dataclass(frozen=True)
class FetchingConfig(WorldConfig):
    """`domain = "fetching"`: fetch the `target` object of the problem file `spec` among movable
    obstacles, none set down in the `forbidden` regions; `instance` a seeded variant of the obstacles'
    poses (0 the file's own); `discount`: γ."""

    INSTANCED: ClassVar[bool] = True

    domain: Literal["fetching"] = "fetching"  # pyright: ignore[reportIncompatibleVariableOverride]
    spec: str = ""  # the problem file (see configs/problems/)
    target: str = "target"  # the object to fetch
    forbidden: list[str] = dataclasses.field(default_factory=list)  # regions where no obstacle may be set down
    instance: int = 0  # the obstacles' poses drawn by this seed (0 the file's own)
    discount: float = 1.0  # γ of the return

    def validate(self, prefix: str) -> None:
        self.validate_world(prefix)
        loaded = self.load_spec(prefix, self.spec)
        if self.target not in [o.name for o in loaded.objects]:
            raise ConfigError(f"{prefix}.target: no object {self.target!r} in {self.spec}")
        if unknown := [r for r in self.forbidden if r not in loaded.regions]:
            raise ConfigError(
                f"{prefix}.forbidden: no region {unknown[0]!r} in {self.spec}; regions are {sorted(loaded.regions)}"
            )

    def make(self) -> Any:
        from envs.fetching import Fetching

        return Fetching(
            self.spec,
            target=self.target,
            instance=self.instance,
            forbidden=tuple(self.forbidden),
            discount=self.discount,
            **self.world(),
        )

    def resolved(self) -> dict[str, Any]:
        keys = ("spec", "target", "forbidden", "instance", "discount")
        return {"domain": self.domain} | {k: getattr(self, k) for k in keys} | self.world()

    @property
    def title(self) -> str:
        return f"fetching, {Path(self.spec).stem} ({self.engine})"


@dataclasses.dataclass(frozen=True)
class SpecConfig(WorldConfig):
    """`domain = "spec"`: any problem file `spec` solved subproblem by subproblem (`envs.chain`; the
    budget is per subproblem search): obstacles parked in `park` (default: the first region that is no
    key region), placements looking ahead unless `lookahead = false`, up to `retries` fresh searches of
    a subproblem that ends without its goal, up to `backtrack` returns per region to the object packed
    before one whose subproblems still fail, and the chain's choices made for the fewest operations
    unless `fewest_operations = false` (then shortest motions, the best-return goal plan)."""

    domain: Literal["spec"] = "spec"  # pyright: ignore[reportIncompatibleVariableOverride]
    spec: str = ""  # the problem file (see configs/problems/)
    park: str = ""  # where obstacles are parked ("": the first region that is no key region)
    lookahead: bool = True  # a placement must leave the next object a placement
    retries: int = 2  # fresh searches of a subproblem that ends without its goal
    backtrack: int = 2  # returns per region to the object packed before one whose subproblems still fail
    fewest_operations: bool = True  # the chain's choices for the fewest operations (false: shortest motions)

    def validate(self, prefix: str) -> None:
        self.validate_world(prefix)
        loaded = self.load_spec(prefix, self.spec)
        fields.integer(f"{prefix}.", self, ("retries", "backtrack"), 0)
        if self.park and self.park not in loaded.regions:
            raise ConfigError(
                f"{prefix}.park: no region {self.park!r} in {self.spec}; regions are {sorted(loaded.regions)}"
            )

    def make(self) -> Any:
        from envs import chain, spec

        return chain.Solver(
            spec.load(self.spec),
            park=self.park or None,
            lookahead=self.lookahead,
            retries=self.retries,
            backtrack=self.backtrack,
            fewest_operations=self.fewest_operations,
            **self.world(),
        )

    def resolved(self) -> dict[str, Any]:
        keys = ("spec", "park", "lookahead", "retries", "backtrack", "fewest_operations")
        return {"domain": self.domain} | {k: getattr(self, k) for k in keys} | self.world()

    @property
    def looks_ahead(self) -> bool:
        return self.lookahead

    @property
    def title(self) -> str:
        greedy = "" if self.lookahead else ", greedy placement"
        return f"{Path(self.spec).stem}, by subproblems{greedy} ({self.engine})"


DOMAINS: dict[str, type[ProblemConfig]] = {
    "synthetic": SyntheticConfig,
    "tracking": TrackingConfig,
    "gtamp": GTAMPConfig,
    "packing": PackingConfig,
    "fetching": FetchingConfig,
    "spec": SpecConfig,
}


def problem_config(**keys: Any) -> ProblemConfig:
    """The problem `keys` describe (a `[problem]` table's keys, `domain` among them), checked."""
    from experiments.config import from_dict

    return from_dict(ProblemConfig, keys, "problem")
