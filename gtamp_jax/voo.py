"""Voronoi Optimistic Optimization (Kim et al. 2020, `docs/references.md`) as a pure-JAX ask/tell optimizer.

Sampling form (the paper's VOO): each proposal is uniform over the box with probability ω, otherwise inside the
Voronoi cell of the best point so far. Optimistic form: the cell is chosen by
`argmax f(x_i) + λ·r_i`, `r_i` the cell's largest distance to its generator, or by the scale-free
`argmax q_i + λ·r_i / diameter` with `q_i` the value's quantile among the evaluated points.

Sampling inside a cell is batched rejection. The reference draws one candidate at a time from a
proposal around the generator whose scale shrinks by `e` after every rejection; here every shrink
level draws a whole block of candidates, tests them against all evaluated points in one matrix
product (the cell of `b` is `{x : 2(x−b)·(p_i−b) ≤ ‖p_i−b‖²  ∀i}`, a set of half-spaces), and keeps
the accepted ones from the widest level first. That keeps the reference's locality while making
one ask of thousands of proposals a handful of matrix products.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer

from gtamp_jax.cells import cell_radii
from gtamp_jax.quadratic import num_neighbours, quadratic_step
from gtamp_jax.spaces import Box
from gtamp_jax.threefry import uniform_at

__all__ = ["VOO", "VOOState", "best_in_window", "cell_radii"]

BLOCK_ROWS = 512  # archive rows per cell test of a one-step chain
WINDOW_ROWS = 64  # pool rows per step of a windowed archive's loops (`VOO.ask_windows`)
MAX_REDRAWS = 8  # fresh chains a proposal may start when its draw repeats another point of the ask


class VOOState(NamedTuple):
    """The archive of evaluated points, preallocated to a fixed capacity."""

    points: jax.Array  # [capacity, d] evaluated κ; NaN past `count`
    values: jax.Array  # [capacity] their values; −inf past `count` and for non-finite evaluations
    count: jax.Array  # [] int32, number of points told (at most capacity)
    num_nonfinite: jax.Array  # [] int32, evaluations that were NaN or ±inf
    num_dropped: jax.Array  # [] int32, points told past capacity inside a trace (an error on the host)
    omega: jax.Array  # [] float32, probability of a uniform proposal (data, so it can be vmapped)
    lam: jax.Array  # [] float32, weight of the cell radius in the optimistic form


PAIRWISE = 64  # rows up to which `repeats` compares every pair; past it, one sort (`m log m`)


def repeats(points: jax.Array, rank: jax.Array, member: jax.Array) -> jax.Array:
    """`[m]` bool: row i of `points [m, d]` equals, in every coordinate, a `member` row of lower `rank`."""
    if points.shape[0] <= PAIRWISE:
        same = jnp.all(points[:, None] == points[None], axis=-1) & member[None, :] & (rank[None, :] < rank[:, None])
        return jnp.any(same, axis=1) & member
    keys = jnp.where(member[:, None], points, jnp.nan)
    order = jnp.lexsort((rank, *(keys[:, j] for j in range(keys.shape[1] - 1, -1, -1))))
    ordered = keys[order]
    same = jnp.concatenate([jnp.zeros(1, bool), jnp.all(ordered[1:] == ordered[:-1], axis=1)])
    return jnp.zeros(points.shape[0], bool).at[order].set(same) & member


def best_index(key: jax.Array, values: jax.Array, valid: jax.Array) -> jax.Array:
    """Index of the largest valid value, ties broken uniformly at random by `key`. The tie-break's
    draw over the whole archive is made only where there is a tie: on the CPU it costs more than the
    rest of a host ask's choice of cell, and a unique best needs none."""
    masked = jnp.where(valid, values, -jnp.inf)
    top = jnp.max(masked)
    ties = valid & (masked == top)
    return jax.lax.cond(
        jnp.sum(ties) > 1,
        lambda: jnp.argmax(jnp.where(ties, jax.random.uniform(key, values.shape), -1.0)),
        lambda: jnp.argmax(ties),
    )


def best_in_window(key: jax.Array, values: jax.Array, start: jax.Array, count: jax.Array) -> jax.Array:
    """`best_index` of the archive held in rows `[start, start + count)` of `values [T]`, as a row of
    `values`: ties are broken by the draws `best_index` makes for the archive alone (its i-th row's
    uniform is `uniform_at(key, i)`). One pass over the archive a block of `WINDOW_ROWS` at a time, each
    block's best merged into the running one, so that a pool sized for a whole search costs what the
    archive holds, not the pool's rows; a NaN value is never the best."""
    last = values.shape[0] - 1

    def block(j, carry):
        best_v, best_u, best_i = carry
        index = j * WINDOW_ROWS + jnp.arange(WINDOW_ROWS)  # within the archive
        v = values[jnp.minimum(start + index, last)]
        held = (index < count) & ~jnp.isnan(v)
        v = jnp.where(held, v, -jnp.inf)
        top = jnp.max(v)
        u = jnp.where(held & (v == top), uniform_at(key, index), -1.0)
        k = jnp.argmax(u)
        better = (top > best_v) | ((top == best_v) & (u[k] > best_u))
        return jnp.where(better, top, best_v), jnp.where(better, u[k], best_u), jnp.where(better, index[k], best_i)

    blocks = (count + WINDOW_ROWS - 1) // WINDOW_ROWS
    first = (jnp.float32(-jnp.inf), jnp.float32(-2.0), jnp.int32(0))
    return start + jax.lax.fori_loop(0, blocks, block, first)[2]


@dataclasses.dataclass(frozen=True)
class VOO:
    """VOO over `space` with a fixed-capacity archive.

    `omega`: probability of a uniform proposal. `form`: "sampling" (best cell, the paper's VOO) or
    "optimistic" (cell by value + λ·radius). `optimism`: "lipschitz" is the Lipschitz bound itself,
    `f(x_i) + λ·r_i` with λ a Lipschitz constant in the objective's units; "quantile" ranks values as
    quantiles in `[0, 1]` and radii as fractions of the box diameter, so one `lam` works across
    objectives of any scale.
    `proposal`: the local proposal around the generator at shrink level `k`: "centered_uniform"
    (the box shrunk by `e^-k` towards the generator), "gaussian" (std `(hi−lo)·e^-k`), or "mixed"
    (each proposal draws its chain from one of the two at random). `first_level`: the chain's widest
    level, 1 as in the reference; 0 starts with draws over the whole box, which, once accepted, are
    uniform over the cell, so that a young archive's large cells are searched at their own extent
    rather than at a fixed fraction of the box. `max_levels` bounds the chain;
    each step tests `block // n` levels of all `n` proposals in one matrix product. `mc_samples` uniform points estimate
    the cell radii of the optimistic form. `quadratic`: probability that a cell proposal follows the
    step of a quadratic model fitted to the generator's nearest evaluated points
    (`gtamp_jax.quadratic`), shrunk until it lies in the cell (0: off, as in the tree searches'
    proposers). `faces`: a cell draw past the box is moved onto its faces (clipped) instead of being
    rejected, so that optima on the boundary, or in a corner, are reached (the tree searches'
    proposers and sequence search keep rejection, with which their benchmarks were made).

    The mixed chains and the model were chosen on the black-box benchmark for robustness: the
    reference's ω = 0.001 with the centered-uniform chain loses to uniform random search on deceptive
    functions (Schwefel), where the Gaussian chains' longer steps escape basins; the model's steps
    follow valleys and bowls that isotropic cell samples climb slowly. `faces`, ω = 0.1 and quadratic
    0.8 (from rejection, 0.3 and 0.5) were chosen on BBOB's tuning instances 6–15
    (`benchmarks/README.md`, BBOB).
    """

    space: Box
    omega: float = 0.1
    form: Literal["sampling", "optimistic"] = "sampling"
    lam: float = 0.5
    optimism: Literal["quantile", "lipschitz"] = "quantile"
    proposal: Literal["centered_uniform", "gaussian", "mixed"] = "mixed"
    capacity: int = 10_000
    block: int = 32  # candidates tested per matrix product of the in-cell chain
    first_level: int = 1
    max_levels: int = 16
    mc_samples: int = 2048
    quadratic: float = 0.8
    faces: bool = True

    jittable = True

    def __post_init__(self):
        if not isinstance(self.space, Box):
            raise ValueError(f"VOO: space must be a gtamp_jax.Box, got {type(self.space).__name__}")
        if not (isinstance(self.omega, (int, float)) and 0.0 <= self.omega <= 1.0):
            raise ValueError(f"VOO: omega must be a probability in [0, 1], got {self.omega!r}")
        if self.form not in ("sampling", "optimistic"):
            raise ValueError(f"VOO: form must be 'sampling' or 'optimistic', got {self.form!r}")
        if self.optimism not in ("quantile", "lipschitz"):
            raise ValueError(f"VOO: optimism must be 'quantile' or 'lipschitz', got {self.optimism!r}")
        if self.proposal not in ("centered_uniform", "gaussian", "mixed"):
            raise ValueError(f"VOO: proposal must be 'centered_uniform', 'gaussian' or 'mixed', got {self.proposal!r}")
        if not isinstance(self.faces, bool):
            raise ValueError(f"VOO: faces must be True or False, got {self.faces!r}")
        if not (isinstance(self.quadratic, (int, float)) and 0.0 <= self.quadratic <= 1.0):
            raise ValueError(f"VOO: quadratic must be a probability in [0, 1], got {self.quadratic!r}")
        if not (isinstance(self.lam, (int, float)) and np.isfinite(self.lam) and self.lam >= 0):
            raise ValueError(f"VOO: lam must be a finite number >= 0, got {self.lam!r}")
        for name in ("capacity", "block", "max_levels", "mc_samples"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"VOO: {name} must be an integer >= 1, got {value!r}")
        level = self.first_level
        if not isinstance(level, (int, np.integer)) or isinstance(level, bool) or not 0 <= level <= self.max_levels:
            raise ValueError(
                f"VOO: first_level must be an integer in [0, max_levels={self.max_levels}] "
                f"(0: the whole box first, 1: the reference), got {level!r}"
            )

    def init(self, key: jax.Array | None = None) -> VOOState:
        """An empty archive. `key` is accepted for the common init/ask/tell signature and unused."""
        del key
        d = self.space.dim
        return VOOState(
            points=jnp.full((self.capacity, d), jnp.nan, jnp.float32),
            values=jnp.full((self.capacity,), -jnp.inf, jnp.float32),
            count=jnp.zeros((), jnp.int32),
            num_nonfinite=jnp.zeros((), jnp.int32),
            num_dropped=jnp.zeros((), jnp.int32),
            omega=jnp.asarray(self.omega, jnp.float32),
            lam=jnp.asarray(self.lam, jnp.float32),
        )

    def ask(self, key: jax.Array, state: VOOState, n: int) -> tuple[jax.Array, VOOState]:
        """`n` proposals `[n, d]`, distinct in float32 and none equal to the cell's generator (a draw that
        repeats one is drawn again), but where `faces` moves several draws onto one point of the box's
        boundary; `key` is consumed. The state is returned unchanged."""
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            raise ValueError(f"VOO.ask: n must be an integer >= 1, got {n!r}")
        return self._ask(key, state, int(n)), state

    def tell(self, state: VOOState, x: jax.Array, y: jax.Array) -> VOOState:
        """Add evaluated points `x [n, d]` with values `y [n]`; non-finite values rank worst."""
        x = jnp.asarray(x, jnp.float32)
        y = jnp.asarray(y, jnp.float32)
        if x.ndim != 2 or x.shape[1] != self.space.dim or y.shape != (x.shape[0],):
            raise ValueError(f"VOO.tell: x must be [n, {self.space.dim}] and y [n]; got x {x.shape} and y {y.shape}")
        if not isinstance(state.count, Tracer) and int(state.count) + x.shape[0] > self.capacity:
            raise ValueError(
                f"VOO.tell: capacity {self.capacity} exceeded ({int(state.count)} told + {x.shape[0]} new); "
                "construct VOO with a larger capacity"
            )
        return self._tell(state, x, y)

    def shift(self, state: VOOState, delta: float) -> VOOState:
        """The archive with every value lowered by `delta`. VOO's choices depend only on differences of
        values, so a caller that tells values relative to the best so far — float32 cannot rank values
        closer than about |f_opt|·1e-7 — moves that origin with this (`maximize` does on the host)."""
        return state._replace(values=state.values - jnp.float32(delta))

    @functools.partial(jax.jit, static_argnames=("self",))
    def _tell(self, state: VOOState, x: jax.Array, y: jax.Array) -> VOOState:
        n = x.shape[0]
        finite = jnp.isfinite(y)
        idx = state.count + jnp.arange(n)
        return state._replace(
            points=state.points.at[idx].set(x, mode="drop"),
            values=state.values.at[idx].set(jnp.where(finite, y, -jnp.inf), mode="drop"),
            count=jnp.minimum(state.count + n, self.capacity).astype(jnp.int32),
            num_nonfinite=state.num_nonfinite + jnp.sum(~finite).astype(jnp.int32),
            num_dropped=state.num_dropped + jnp.sum(idx >= self.capacity).astype(jnp.int32),
        )

    def ask_windows(
        self,
        keys: jax.Array,
        points: jax.Array,
        values: jax.Array,
        quantile: jax.Array,
        start: jax.Array,
        count: jax.Array,
        omega: jax.Array,
        leader: jax.Array,
        archive: jax.Array,
        lane: jax.Array,
    ) -> jax.Array:
        """One proposal `[m, d]` per lane from archives stored as windows of one pool: the tree searches'
        many small archives in arrays whose shapes do not depend on what they hold, so that a search
        compiles this once. Archive a is rows `[start[a], start[a] + count[a])` of `points [T, d]` and
        `values [T]` (`quantile [T]`: each row's value quantile within its archive, which the optimistic
        form reads), asked with uniform probability `omega[a]`. Lane i asks archive `archive[i]` with key
        `keys[lane[i]]` and draws what `ask(keys[lane[i]], that archive alone, 1)` draws, except that the
        lanes of an archive all draw in the cell of one best point, picked by `keys[leader[a]]` (ties
        broken once, not per lane). Loops over an archive run to its count, not the pool's size.
        Traceable; the caller jits it."""
        parts = jax.vmap(lambda k: jax.random.split(k, 5))(keys)
        window = functools.partial(self._window_generator, points, values, quantile)
        generator = jax.vmap(window)(parts[leader, 0], parts[leader, 1], start, count)

        def one(p: jax.Array, a: jax.Array) -> jax.Array:
            state = self.init()._replace(points=points, values=values, count=count[a], omega=omega[a])
            return self._around(p[2], p[3], p[4], state, generator[a], 1, window=(start[a], count[a]))[0]

        return jax.vmap(one)(parts[lane], archive)

    def _window_generator(
        self,
        points: jax.Array,
        values: jax.Array,
        quantile: jax.Array,
        k_pick: jax.Array,
        k_radius: jax.Array,
        start: jax.Array,
        count: jax.Array,
    ) -> jax.Array:
        """`_generator` of the archive in rows `[start, start + count)`, as a row of the pool."""
        if self.form != "optimistic":
            return best_in_window(k_pick, values, start, count)
        radii = self._window_radii(k_radius, points, start, count)
        if self.optimism == "lipschitz":
            score = values + self.lam * radii
        else:
            score = quantile + self.lam * radii / self.space.diameter
        return best_in_window(k_pick, score, start, count)

    def _window_radii(self, key: jax.Array, points: jax.Array, start: jax.Array, count: jax.Array) -> jax.Array:
        """`cell_radii` `[T]` of the archive in rows `[start, start + count)` (0 elsewhere), its nearest
        generators found a block of rows at a time."""
        space, pool = self.space, points.shape[0]
        rows = min(WINDOW_ROWS, pool)
        mid = jnp.asarray((space.lo + space.hi) / 2, points.dtype)
        u = space.sample(key, self.mc_samples) - mid

        def block(j, carry):
            best, nearest = carry
            lo = jnp.minimum(start + j * rows, pool - rows)
            index = lo + jnp.arange(rows)
            v = (index >= start) & (index < start + count)
            p = jax.lax.dynamic_slice_in_dim(points, lo, rows)
            sq = jnp.where(v[None, :], space.pairwise_sq_distance(u, jnp.where(v[:, None], p - mid, 0.0)), jnp.inf)
            k = jnp.argmin(sq, axis=1)
            near = jnp.min(sq, axis=1)
            closer = near < best
            return jnp.where(closer, near, best), jnp.where(closer, index[k], nearest)

        init = (jnp.full(self.mc_samples, jnp.inf, points.dtype), jnp.zeros(self.mc_samples, jnp.int32))
        best, nearest = jax.lax.fori_loop(0, (count + rows - 1) // rows, block, init)
        radii = jax.ops.segment_max(jnp.sqrt(best), nearest, num_segments=pool)
        inside = (jnp.arange(pool) >= start) & (jnp.arange(pool) < start + count)
        return jnp.where(inside, jnp.maximum(radii, 0.0), 0.0)

    @functools.partial(jax.jit, static_argnames=("self", "n"))
    def _ask(self, key: jax.Array, state: VOOState, n: int) -> jax.Array:
        k_pick, k_radius, k_cell, k_uniform, k_mix = jax.random.split(key, 5)
        return self._around(k_cell, k_uniform, k_mix, state, self._generator(k_pick, k_radius, state), n)

    def _generator(self, k_pick: jax.Array, k_radius: jax.Array, state: VOOState) -> jax.Array:
        """The index of the point whose cell the next proposals search: the best, or the optimistic form's."""
        valid = jnp.arange(self.capacity) < state.count
        if self.form == "optimistic":
            radii = cell_radii(k_radius, self.space, state.points, valid, self.mc_samples)
            if self.optimism == "lipschitz":
                score = state.values + state.lam * radii
            else:
                ranked = jnp.where(valid, state.values, -jnp.inf)
                quantile = jnp.argsort(jnp.argsort(ranked)).astype(jnp.float32) - (self.capacity - state.count)
                quantile = quantile / jnp.maximum(state.count - 1, 1).astype(jnp.float32)
                score = quantile + state.lam * radii / self.space.diameter
            return best_index(k_pick, score, valid)
        return best_index(k_pick, state.values, valid)

    def _around(
        self,
        k_cell: jax.Array,
        k_uniform: jax.Array,
        k_mix: jax.Array,
        state: VOOState,
        generator: jax.Array,
        n: int,
        window: tuple[jax.Array, jax.Array] | None = None,
    ) -> jax.Array:
        """`n` proposals: each uniform with probability ω, else in the cell of `generator`; with `window`
        `(start, count)`, the archive is those rows of `state.points` (`ask_windows`)."""
        valid = jnp.arange(state.points.shape[0]) < state.count
        b = state.points[generator]
        use_uniform = (jax.random.uniform(k_mix, (n,)) < state.omega) | (state.count == 0)
        step = model_rows = None
        if self.quadratic > 0:
            model_rows = (jax.random.uniform(jax.random.fold_in(k_mix, 1), (n,)) < self.quadratic) & ~use_uniform
            step = jax.lax.cond(
                jnp.any(model_rows) & (state.count >= num_neighbours(self.space.dim, self.capacity)),
                lambda: quadratic_step(self.space, state.points, state.values, state.count, b, state.values[generator]),
                lambda: jnp.zeros_like(b),
            )
        in_cell = self.sample_in_cell(k_cell, state.points, valid, b, n, step, model_rows, ~use_uniform, window)
        uniform = self.space.sample(k_uniform, n)
        if n == 1:
            return jnp.where(use_uniform[:, None], uniform, in_cell)
        rank = jnp.where(use_uniform, n, 0) + jnp.arange(n)  # cell draws first, then uniform ones by row

        def redraw(carry):  # a uniform draw that repeats an earlier proposal is drawn again
            tries, x = carry
            again = repeats(x, rank, jnp.ones(n, bool)) & use_uniform
            fresh = self.space.sample(jax.random.fold_in(k_uniform, tries + 1), n)
            return tries + 1, jnp.where(again[:, None], fresh, x)

        def clash(carry):
            tries, x = carry
            return (tries < MAX_REDRAWS) & jnp.any(repeats(x, rank, jnp.ones(n, bool)) & use_uniform)

        x = jnp.where(use_uniform[:, None], uniform, in_cell)
        return jax.lax.while_loop(clash, redraw, (jnp.zeros((), jnp.int32), x))[1]

    def _cell_test(
        self,
        points: jax.Array,
        valid: jax.Array,
        b: jax.Array,
        window: tuple[jax.Array, jax.Array] | None,
        one_step: bool,
    ) -> Callable[[jax.Array], jax.Array]:
        """Whether offsets `[m, d]` from `b` lie in `b`'s Voronoi cell among the archive `points`: all
        rows at once, `BLOCK_ROWS` at a time up to the last valid one (`one_step` asks of a large
        archive), or a `window`'s rows `WINDOW_ROWS` at a time."""
        space = self.space
        weights = jnp.asarray(space.weights, jnp.float32)
        capacity = points.shape[0]

        def half_spaces(p: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array]:  # rows -> p_i − b, ‖p_i − b‖²
            rel = jnp.where(v[:, None], space.difference(p, b), 0.0)
            return rel, jnp.where(v, jnp.sum(weights * rel**2, -1), jnp.inf)

        def test(offsets: jax.Array, rel: jax.Array, half: jax.Array, v: jax.Array) -> jax.Array:  # [m, d] -> [m]
            if space.is_linear:
                return jnp.all(2.0 * (offsets * weights) @ rel.T <= half[None, :], axis=1)
            to_b = jnp.sum(weights * offsets**2, -1)
            to_p = space.sq_distance(offsets[:, None, :], rel[None, :, :])
            return jnp.all((to_b[:, None] <= to_p) | ~v[None, :], axis=1)

        if window is not None:
            start, count = window
            span = min(WINDOW_ROWS, capacity)

            def in_window(offsets: jax.Array) -> jax.Array:
                def block(j, ok):
                    lo = jnp.minimum(start + j * span, capacity - span)  # clamped; repeats test twice, harmlessly
                    index = lo + jnp.arange(span)
                    v = (index >= start) & (index < start + count)
                    rel, half = half_spaces(jax.lax.dynamic_slice_in_dim(points, lo, span), v)
                    return ok & test(offsets, rel, half, v)

                return jax.lax.fori_loop(0, (count + span - 1) // span, block, jnp.ones(offsets.shape[0], bool))

            return in_window
        if one_step and capacity > BLOCK_ROWS:
            # the last block is clamped inside the archive; the rows it repeats are tested twice, harmlessly
            blocks = (jnp.max(jnp.where(valid, jnp.arange(capacity), -1)) + BLOCK_ROWS) // BLOCK_ROWS

            def in_blocks(offsets: jax.Array) -> jax.Array:
                def block(j, ok):
                    start = jnp.minimum(j * BLOCK_ROWS, capacity - BLOCK_ROWS)
                    v = jax.lax.dynamic_slice_in_dim(valid, start, BLOCK_ROWS)
                    rel, half = half_spaces(jax.lax.dynamic_slice_in_dim(points, start, BLOCK_ROWS), v)
                    return ok & test(offsets, rel, half, v)

                return jax.lax.fori_loop(0, blocks, block, jnp.ones(offsets.shape[0], bool))

            return in_blocks
        rel, half = half_spaces(points, valid)
        return lambda offsets: test(offsets, rel, half, valid)

    def _drawer(
        self, k_kind: jax.Array, n: int, chunk: int, b: jax.Array, step: jax.Array | None, model_rows: jax.Array | None
    ) -> Callable[[jax.Array, jax.Array], jax.Array]:
        """`draw(key, levels [n, chunk]) -> offsets [n, chunk, d]` from `b` at shrink `e^-level`: the
        proposal's distribution (`k_kind` picks the rows of a "mixed" one), or along a model's `step`."""
        space = self.space
        d = space.dim
        lo, hi = jnp.asarray(space.lo, jnp.float32), jnp.asarray(space.hi, jnp.float32)
        gaussian_rows = {
            "gaussian": jnp.ones((n, 1, 1), bool),
            "centered_uniform": jnp.zeros((n, 1, 1), bool),
            "mixed": jax.random.bernoulli(k_kind, 0.5, (n, 1, 1)),
        }[self.proposal]
        model = jnp.zeros(d) if step is None else step
        rows = jnp.ones(n, bool) if model_rows is None else model_rows
        along_rows = rows[:, None, None] & jnp.any(model != 0)
        noise = 0.1 * jnp.sqrt(jnp.sum(model**2) / d)

        def draw(step_key: jax.Array, levels: jax.Array) -> jax.Array:
            shrink = jnp.exp(-levels.astype(jnp.float32))[..., None]
            k_normal, k_uniform = jax.random.split(step_key)
            normal = jax.random.normal(k_normal, (n, chunk, d))  # a draw the proposal does not use is compiled away
            uniform = jax.random.uniform(k_uniform, (n, chunk, d), minval=lo - b, maxval=hi - b) * shrink
            if self.proposal == "centered_uniform":
                x = uniform
            elif self.proposal == "gaussian":
                x = normal * (hi - lo) * shrink
            else:
                x = jnp.where(gaussian_rows, normal * (hi - lo) * shrink, uniform)
            if step is None:
                return x
            return jnp.where(along_rows, (model + noise * normal) * shrink * np.e, x)

        return draw

    def sample_in_cell(
        self,
        key: jax.Array,
        points: jax.Array,
        valid: jax.Array,
        b: jax.Array,
        n: int,
        step: jax.Array | None = None,
        model_rows: jax.Array | None = None,
        live: jax.Array | None = None,
        window: tuple[jax.Array, jax.Array] | None = None,
    ) -> jax.Array:
        """`n` independent points `[n, d]` in the Voronoi cell of `b`, distinct in float32 and none equal
        to `b`.

        Each proposal follows the reference's rejection chain: one draw at shrink level
        `first_level`, then the next, … and
        the first draw inside the cell is kept. Each step draws `chunk` levels of every proposal's chain;
        a proposal with no accepted draw by `max_levels` takes its draw closest to `b`. Where one
        step holds every level (an ask of one or two with the defaults), an archive past `BLOCK_ROWS`
        rows is tested in blocks up to its last valid point, so that a host loop's young archive costs
        what it holds, not its capacity. With a
        model `step` (non-zero), the `model_rows [n]` draw `step·e^(1−k)` plus noise a tenth its
        length at level `k` instead.

        Deep levels draw within a few float32 steps of `b`, where two draws (or a draw and `b`) can be the
        same number: such a draw starts a fresh chain at `first_level` (up to `MAX_REDRAWS` times), so
        each row keeps its own level. Only the `live [n]` rows (default all) count as taken — a row the
        caller replaces needs no room — and with `faces`, points on the box's boundary may repeat.
        With `window` `(start, count)` the archive is rows `[start, start + count)` of `points` (`valid`
        unread), tested `WINDOW_ROWS` at a time up to its count.
        """
        space = self.space
        d = space.dim
        lo, hi = jnp.asarray(space.lo, jnp.float32), jnp.asarray(space.hi, jnp.float32)
        weights = jnp.asarray(space.weights, jnp.float32)
        chunk = int(np.clip(self.block // n, 1, self.max_levels))
        one_step = self.first_level + chunk > self.max_levels  # every level of the chain in one draw
        inside = self._cell_test(points, valid, b, window, one_step)
        k_kind, key = jax.random.split(key)
        draw = self._drawer(k_kind, n, chunk, b, step, model_rows)

        live = jnp.ones(n, bool) if live is None else live
        order = jnp.arange(n)

        def cond(carry):
            _, level, done, _, _, _ = carry
            return jnp.any(~done & (level <= self.max_levels))

        def body(carry):
            step_index, level, done, chosen, closest, redraws = carry
            levels = level[:, None] + jnp.arange(chunk)[None, :]  # [n, chunk]
            offsets = draw(jax.random.fold_in(key, self.first_level + step_index * chunk), levels)
            x = b + offsets
            if self.faces:  # a draw past the box lands on its faces instead of being rejected
                x = jnp.clip(x, lo, hi)
                offsets = x - b
            ok = inside(offsets.reshape(n * chunk, d)).reshape(n, chunk)
            ok &= jnp.all((x >= lo) & (x <= hi), axis=-1) & (levels <= self.max_levels)
            first = jnp.argmax(ok, axis=1)
            accept = ~done & jnp.any(ok, axis=1)
            drawn = x[order, first]
            if n == 1:
                again = jnp.all(drawn == b, axis=-1)
            else:  # b ranks first, then the rows already chosen, then this step's by row
                taken = jnp.concatenate([b[None], jnp.where(done[:, None], chosen, drawn)])
                rank = jnp.concatenate([jnp.zeros(1, jnp.int32), 1 + order + jnp.where(done, 0, n)])
                member = jnp.concatenate([jnp.ones(1, bool), live & (done | accept)])
                again = repeats(taken, rank, member)[1:]
            again &= accept & live & (redraws < MAX_REDRAWS)
            if self.faces:
                again &= ~jnp.any((drawn == lo) | (drawn == hi), axis=-1)
            accept &= ~again
            chosen = jnp.where(accept[:, None], drawn, chosen)
            sq = jnp.where(levels <= self.max_levels, jnp.sum(weights * offsets**2, -1), jnp.inf)
            nearest = x[order, jnp.argmin(sq, axis=1)]
            closest = jnp.where(done[:, None], closest, jnp.clip(nearest, lo, hi))
            level = jnp.where(again, self.first_level, level + chunk)
            return step_index + 1, level, done | accept, chosen, closest, redraws + again

        init = (
            jnp.zeros((), jnp.int32),
            jnp.full((n,), self.first_level, jnp.int32),
            jnp.zeros((n,), bool),
            jnp.zeros((n, d), jnp.float32),
            jnp.zeros((n, d), jnp.float32),
            jnp.zeros((n,), jnp.int32),
        )
        _, _, done, chosen, closest, _ = jax.lax.while_loop(cond, body, init)
        return jnp.where(done[:, None], chosen, closest)
