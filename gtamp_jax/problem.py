"""The problem protocol every planner and domain shares (`docs/planners.md`, `docs/own-problem.md`).

A plan skeleton fixes one operator per depth; each leaves continuous parameters κ open. A problem
gives the κ space at each depth and a pure, vmap-able transition. κ of different operators share one
array padded to the widest operator (`kappa_dim`, by default the widest `space(depth)`); `space(depth)`
says how many entries are real.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.spaces import Box

__all__ = ["Padded", "Problem", "Transition", "check", "kappa_dim", "padded"]


class Transition(NamedTuple):
    """What one operator does to a state: `step(state, depth, κ) -> Transition`."""

    state: Any  # the next state pytree (the unchanged state when infeasible)
    reward: Any  # [] float32 (a jax.Array in traced code; NumPy `[B]` from host-side batches)
    feasible: Any  # [] bool; an infeasible κ is a dead end, never an error
    goal: Any  # [] bool; the next state satisfies the goal


@runtime_checkable
class Problem(Protocol):
    """A skeleton's continuous search problem.

    `horizon`: number of operators. `discount`: γ in `Σ γ^t r_t`. `space(depth)`: the `Box` of the
    operator at `depth`. Optional `kappa_dim`: width of the padded κ array, at least every
    `space(depth)`'s `dim` (entries past an operator's dims are ignored); without it, the widest
    `space(depth)`. `init_state()`: the root state pytree. `step(state, depth, kappa)`: pure JAX,
    traceable with `depth` a traced int32 and `kappa` of shape `[kappa_dim]`, so planners can `vmap`
    it over a batch of leaves.

    Optional, for searches that try several κ before committing one (`Expansion.attempts`):
    `screen(state, depth, kappa) -> int32[]`, pure like `step`, a cheap necessary condition of
    feasibility — how many of the operator's `parts(depth)` equal slices of κ (default one) pass, in
    order; `step` may only find κ feasible when all of them do.
    """

    horizon: int
    discount: float

    def space(self, depth: int) -> Box: ...

    def init_state(self) -> Any: ...

    def step(self, state: Any, depth: jax.Array, kappa: jax.Array) -> Transition: ...


class Padded(NamedTuple):
    """Every depth's box in the padded κ layout, so one traced index picks an operator's space."""

    lo: np.ndarray  # [horizon, kappa_dim]
    width: np.ndarray  # [horizon, kappa_dim]; 1 past an operator's dims
    used: np.ndarray  # [horizon, kappa_dim] bool; False past an operator's dims
    weights: np.ndarray  # [horizon, kappa_dim] the box metric on the unit cube, 0 where unused

    def to_unit(self, depth: np.ndarray, kappa: np.ndarray) -> np.ndarray:
        return np.where(self.used[depth], (kappa - self.lo[depth]) / self.width[depth], 0.0)

    def from_unit(self, depth: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.where(self.used[depth], self.lo[depth] + u * self.width[depth], 0.0).astype(np.float32)


def kappa_dim(problem: Problem) -> int:
    """The padded κ width: `problem.kappa_dim` where the problem gives one, else its widest operator."""
    given = getattr(problem, "kappa_dim", None)
    if given is not None:
        if isinstance(given, bool) or not isinstance(given, (int, np.integer)) or given < 1:
            raise ValueError(f"problem.kappa_dim must be an integer >= 1 (or left out), got {given!r}")
        return int(given)
    widths = []
    for t in range(problem.horizon):
        box = problem.space(t)
        if not isinstance(box, Box):
            raise ValueError(f"problem.space({t}) must return a gtamp_jax.Box, got {type(box).__name__}")
        widths.append(box.dim)
    return max(widths)


def padded(problem: Problem) -> Padded:
    h, kd = problem.horizon, kappa_dim(problem)
    lo = np.zeros((h, kd), np.float32)
    width = np.ones((h, kd), np.float32)
    used = np.zeros((h, kd), bool)
    weights = np.zeros((h, kd), np.float32)
    for t in range(h):
        box = problem.space(t)
        if not isinstance(box, Box):
            raise ValueError(f"problem.space({t}) must return a gtamp_jax.Box, got {type(box).__name__}")
        if box.dim > kd:
            raise ValueError(f"problem.space({t}) has {box.dim} dims but problem.kappa_dim is {kd}; raise kappa_dim")
        d = box.dim
        lo[t, :d], width[t, :d], used[t, :d] = box.lo, box.hi - box.lo, True
        w = np.asarray(box.weights, np.float64) * (box.hi - box.lo) ** 2
        weights[t, :d] = w / w.max()
    return Padded(lo, width, used, weights)


def check(problem: Problem) -> None:
    """Fail at the boundary, naming the field, when `problem` does not follow the protocol."""
    value = getattr(problem, "horizon", None)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"problem.horizon must be an integer >= 1, got {value!r}")
    discount = getattr(problem, "discount", None)
    if isinstance(discount, bool) or not isinstance(discount, (int, float)) or not 0.0 <= discount <= 1.0:
        raise ValueError(f"problem.discount must be a number in [0, 1], got {discount!r}")
    kd = padded(problem).lo.shape[1]  # every space(depth) a Box that fits the width
    state = problem.init_state()
    kappa = jax.ShapeDtypeStruct((kd,), jnp.float32)
    depth = jax.ShapeDtypeStruct((), jnp.int32)
    try:
        out = jax.eval_shape(problem.step, state, depth, kappa)
    except Exception as err:
        raise ValueError(
            f"problem.step(state, depth, kappa) failed on init_state(), an int32 depth and "
            f"float32 kappa[{kd}]: {type(err).__name__}: {err}"
        ) from None
    if not isinstance(out, Transition):
        raise ValueError(
            f"problem.step must return a Transition(state, reward, feasible, goal), got {type(out).__name__}"
        )
    for name, kind in (("reward", "floating"), ("feasible", "bool"), ("goal", "bool")):
        leaf = getattr(out, name)
        ok = leaf.shape == () and (
            jnp.issubdtype(leaf.dtype, jnp.floating) if kind == "floating" else leaf.dtype == jnp.bool_
        )
        if not ok:
            raise ValueError(
                f"problem.step: Transition.{name} must be a {kind} scalar, got {leaf.dtype}{list(leaf.shape)}"
            )
    want = jax.tree.structure(state)
    if jax.tree.structure(out.state) != want:
        raise ValueError(
            f"problem.step: Transition.state must have init_state()'s structure {want}, "
            f"got {jax.tree.structure(out.state)}"
        )
    for path, (a, b) in zip(
        jax.tree_util.tree_flatten_with_path(state)[0],
        zip(jax.tree.leaves(state), jax.tree.leaves(out.state), strict=True),
        strict=True,
    ):
        a = jnp.asarray(a)
        if a.shape != b.shape or a.dtype != b.dtype:
            where = jax.tree_util.keystr(path[0])
            raise ValueError(
                f"problem.step: Transition.state{where} is {b.dtype}{list(b.shape)} but init_state() "
                f"gives {a.dtype}{list(a.shape)}; keep shapes and dtypes fixed"
            )
