"""Best-first search over κ prefixes with Voronoi bounds, and plan-skeleton switching (`docs/planners.md`).

A prefix `K^d = (κ_1..κ_d)` is a path of the prefix tree; each κ_t owns the Voronoi cell `V_t` among
its siblings (the κ tried at position t under the same prefix), so the siblings of a node partition
the operator's box. The bound of a prefix is

    B(K^d) = Σ_{t≤d} γ^{t-1} r_t  +  λ · Σ_{t≤d} γ^{t-1} radius(V_t)  +  γ^d ĥ(s_d)

(radii on the unit cube of each operator, ĥ an admissible estimate of the value still to come; 0 after a
goal and, with the problem's ĥ, after an infeasible κ, whose cell's optimism is then its radius — a
learned ĥ, below, is tight enough to lend the cell the step it missed instead). The open prefixes are
the tree's frontier: a prefix whose last node has been extended is represented by its extensions, whose
cells cover every continuation. Each iteration takes the `batch` open prefixes of largest bound and cuts
each where its optimism is largest: refining at κ_t's node (a VOO sample, which splits a cell and adds
a sibling prefix) when `λ·γ^{t-1}·radius_t` is largest, or extending by κ_{d+1} (a uniform sample;
the new cell is the whole box, whose radius is its optimism when ĥ says less) when `γ^d·max(ĥ(s_d),
λ·radius(box))` is. With probability ω a refinement draws anywhere in its operator's box instead, so a
step whose feasible κ are a fraction f of the box finds one in about 1/(ω·f) draws however the bounds
rank its cells. A prefix after which nothing is feasible at all (a grasp from which no placement is
reachable) would keep its continuations' optimism forever, as every failure scores alike; after many
more failed tries than a node needs for its first feasible κ it is a dead end (`dead_end`), valued by
what its continuations scored, so its own cell is split instead. All cuts are evaluated in one batched
call per skeleton.

A problem without `heuristic` gets one learned from the search (`learn_heuristic`): ĥ after depth
d is the best return-to-go seen from depth d on any path searched so far (0 where none has gone), so a
prefix is ranked as if it could be continued as well as the best continuation found; `graft` makes
that literal for an extension, whose first κ is the incumbent's κ at that depth. Such an ĥ is not
admissible, so it neither certifies nor licenses pruning.

With `refine = "best"` the bound picks the node to refine and VOO the cell it splits there: the cell
of the sibling with the best return through it, unless κ_t ties with that one (equal values say
nothing, so the radii spread the draws). Splitting the chosen prefix's own cell (the default) makes
the search space-filling: in 10 and 20 dimensions the radius term outweighs every difference of
value between siblings, and a step with a small feasible set (Shekel) is searched as uniform draws
would. VOO's choice, from its first shrink level (`first_level = 1`), maximises return far better
there (`benchmarks/README.md`), but a goal-seeking subproblem of a chain, whose feasible κ cost a
motion plan each, reaches its goal later with it, so it is not the default. Either keeps the bound
valid; a certificate then needs the largest bound's own cell split, which "best" defers.

A climb of infeasible values can stop on a plateau that no feasible κ is near; `restart` then makes
the node's in-cell draws forget its κ so far (VOOT's restart), while its cells keep them.

Several skeletons share one queue; a skeleton whose best bound falls below the best complete return
found is pruned. The search stops at the budget, or when the best complete return is within
`tolerance` of every open bound: a certificate of optimality when ĥ is admissible and the radii hold
the Lipschitz slack — claimed (`certificate`) only where the bound can be one: λ absolute (a range of
rewards seen so far is no Lipschitz constant) and every operator's radii exact (Monte-Carlo radii
underestimate a cell); otherwise the stop is a heuristic and `certificate` is None. Plain best-first
(`use_radius = False`) has no bound on unexplored cells, so it neither certifies nor prunes; it spends
the budget.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, Literal

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax import cells, compiles, fields, parts
from gtamp_jax.evaluate import StateTable, batch_rows, bucket, evaluator, pad, quick_jit
from gtamp_jax.parts import DeadEnds, Proposal
from gtamp_jax.problem import Problem, check, kappa_dim, padded
from gtamp_jax.proposers import archive_start
from gtamp_jax.spaces import Box
from gtamp_jax.tree import NO_CHILD, NO_EDGE, NO_PARENT, ROOT_INDEX, Tree
from gtamp_jax.voo import VOO
from gtamp_jax.voot import SearchResult

__all__ = ["Bound", "SequenceConfig", "search"]

Heuristic = Callable[[Any, np.ndarray], np.ndarray]


@dataclasses.dataclass(frozen=True)
class Bound:
    """The bound a prefix is searched by: value + `lam`·cell radius, `lam` the return per unit of
    unit-cube distance, absolute or (`lam_units` "reward_range") in units of the range of one-step
    rewards seen so far, so one value serves any reward scale (the bound is then a heuristic one).
    `use_radius` False drops the radius (plain best-first); `tolerance`: the certificate's gap.
    Operators of at most `exact_max_dim` dims get exact cell radii (scipy), wider ones Monte-Carlo
    radii from `mc_samples` points."""

    lam: float = 0.2
    lam_units: Literal["reward_range", "absolute"] = "reward_range"
    use_radius: bool = True
    tolerance: float = 1e-6
    exact_max_dim: int = 3
    mc_samples: int = 1024

    def validate(self, owner: str) -> None:
        if not (fields.number(self.lam) and self.lam >= 0):
            raise ValueError(f"{owner}: lam must be a finite number >= 0, got {self.lam!r}")
        fields.choice(owner, self, "lam_units", ("reward_range", "absolute"))
        fields.flag(owner, self, ("use_radius",))
        if not self.tolerance >= 0:
            raise ValueError(f"{owner}: tolerance must be >= 0, got {self.tolerance!r}")
        fields.integer(owner, self, ("exact_max_dim",), 0)
        fields.integer(owner, self, ("mc_samples",), 1)


@dataclasses.dataclass(frozen=True)
class SequenceConfig(parts.Composed):
    """Sequence search as parts (`gtamp_jax.parts`): `batch` prefixes cut per iteration; the
    `proposal` of its refinements (VOO only: a refinement draws uniformly over its operator's box with
    probability `omega`, else in a cell from `first_level`, and `restart`s as VOOT's nodes do); the
    `bound` it orders prefixes by; its `dead_ends` (a prefix whose continuations are all infeasible
    leaves the queue, valued by the best of them, so its own cell is split next). `refine`: which cell
    a refinement at κ_t's node splits — "own" (κ_t's, as the bound alone would) or "best" (the sibling's
    with the best return through it, as VOO samples). `graft`: an extension's first κ is the one the
    best prefix took at that depth. `learn_heuristic`: learn ĥ even where the problem has a
    `heuristic`. `stop_at_goal`: end after the iteration that reaches the first goal.

    The default proposal draws over the whole cell without restarts and a prefix is a dead end after 8
    infeasible κ and 16 times the mean first-feasible tries (chosen on the planning tuning seeds)."""

    OWNER: ClassVar[str] = "sequence search"
    UNREAD: ClassVar[tuple[str, ...]] = ("form", "lam", "omega_decay")  # proposal fields it never reads

    batch: int = 8
    proposal: Proposal = Proposal(first_level=0, restart=0)
    bound: Bound = Bound()
    dead_ends: DeadEnds = DeadEnds(after=8, scale=16.0)
    refine: Literal["own", "best"] = "own"
    graft: bool = True
    learn_heuristic: bool = False
    stop_at_goal: bool = False

    def validate(self) -> None:
        owner = "sequence search"
        fields.integer(owner, self, ("batch",), 1)
        self.proposal.validate(owner)
        fields.choice(owner, self.proposal, "kind", ("voo",), label="proposer")
        parts.unread(owner, self.proposal, self.UNREAD, "sequence search")
        self.bound.validate(owner)
        self.dead_ends.validate(owner, SequenceConfig().dead_ends)
        fields.choice(owner, self, "refine", ("own", "best"))
        fields.flag(owner, self, ("graft", "learn_heuristic", "stop_at_goal"))


@quick_jit(static_argnames=("first_level",))
def _cut(
    keys: jax.Array,
    points: jax.Array,
    start: jax.Array,
    count: jax.Array,
    generator: jax.Array,
    extend: jax.Array,
    first_level: int,
) -> jax.Array:
    """Per lane a unit-cube κ: uniform when extending, else inside the cell of pool row `generator` among
    its node's κ, rows `[start, start + count)` of the pool `points [T, kd]` (`VOO.sample_in_cell`'s
    window: shapes fixed by the search, not by what the nodes hold)."""
    dim = points.shape[1]
    voo = VOO(
        Box([0.0] * dim, [1.0] * dim), capacity=points.shape[0], quadratic=0.0, first_level=first_level, faces=False
    )
    valid = jnp.zeros(points.shape[0], bool)  # unread: every lane tests its window

    def one(key, s, n, g, ext):
        k_cell, k_uniform = jax.random.split(key)
        inside = voo.sample_in_cell(k_cell, points, valid, points[g], 1, window=(s, n))[0]
        return jnp.where(ext, jax.random.uniform(k_uniform, (dim,)), inside)

    return jax.vmap(one)(keys, start, count, generator, extend)


class _ToGo:
    """ĥ from the search itself: the best return-to-go seen from each depth, over every prefix's path."""

    def __init__(self, horizon: int, gamma: float):
        self.best = np.full(horizon + 1, -np.inf)
        self.gamma = gamma

    def see(self, ret: np.ndarray, paths: np.ndarray, new: np.ndarray, depth: np.ndarray) -> None:
        h = paths.shape[1]
        steps = paths[new]  # [m, H]
        upto = np.where(steps >= 0, ret[np.maximum(steps, 0)], np.nan)  # return of each prefix of the path
        before = np.concatenate([np.zeros((len(new), 1)), upto[:, :-1]], axis=1)  # [m, H] return before depth d
        togo = (ret[new][:, None] - before) / self.gamma ** np.arange(h)[None, :]
        togo = np.where(np.arange(h)[None, :] <= depth[:, None], togo, -np.inf)
        self.best[:h] = np.maximum(self.best[:h], togo.max(axis=0))

    def values(self) -> np.ndarray:
        """`[H + 1]` ĥ after each depth; 0 where no path has gone yet."""
        return np.where(np.isfinite(self.best), self.best, 0.0)


class _Skeleton:
    """One skeleton's prefix tree with its per-edge prefix return, radius, ĥ and path table."""

    def __init__(self, index: int, problem: Problem, heuristic: Heuristic | None, cfg: SequenceConfig):
        check(problem)
        self.index, self.problem, self.cfg = index, problem, cfg
        # one step has nothing after it: ĥ = 0 is exact there, nothing to learn
        learn = heuristic is None and problem.horizon > 1
        self.learned = _ToGo(problem.horizon, float(problem.discount)) if learn else None
        self.heuristic = heuristic
        self.geometry = padded(problem)
        self.horizon, self.gamma = problem.horizon, float(problem.discount)
        self.tree = Tree(kappa_dim(problem))
        self.tree.add_root()
        self.states = StateTable(problem.init_state())
        self.evaluate = evaluator(problem)
        self.root_h = (
            float(np.asarray(heuristic(self.states.gather(np.array([0])), np.array([0])))[0]) if heuristic else 0.0
        )
        self.units = {t: _unit_box(problem.space(t).dim, self.geometry.weights[t]) for t in range(self.horizon)}
        cap = 256
        self.ret = np.zeros(cap)  # [E] Σ γ^{t-1} r_t of the prefix ending in the edge
        self.radius = np.zeros(cap)  # [E] radius of the edge's cell among its siblings
        self.h = np.zeros(cap)  # [E] ĥ after the edge (0 for a goal or at the horizon)
        self.h_depth = np.full(cap, -1, np.int64)  # [E] the depth whose ĥ the edge carries (−1: none)
        self.gap = np.full(cap, np.inf)  # [E] distance to the nearest sibling
        self.paths = np.full((cap, self.horizon), -1, np.int64)  # [E, H] the prefix's edges, root first
        self.best_below = np.full(cap, -np.inf)  # [E] the best prefix return through the edge
        self.pruned: dict | None = None
        self.evaluations = 0
        self.first_feasible: list[int] = []  # per node that has one: the κ it tried up to its first feasible
        self.start: dict[int, int] = {}  # node -> index of its first κ that in-cell draws still see (`restart`)

    def _reserve(self, n: int) -> None:
        cap = self.ret.shape[0]
        if n <= cap:
            return
        size = max(2 * cap, n)
        for name, fill in (
            ("ret", 0.0),
            ("radius", 0.0),
            ("h", 0.0),
            ("h_depth", -1),
            ("gap", np.inf),
            ("paths", -1),
            ("best_below", -np.inf),
        ):
            old = getattr(self, name)
            new = np.full((size, *old.shape[1:]), fill, old.dtype)
            new[:cap] = old
            setattr(self, name, new)

    def lam(self) -> float:
        """λ in return per unit-cube distance."""
        if self.cfg.bound.lam_units == "absolute":
            return self.cfg.bound.lam
        r = self.tree.edge_reward[: self.tree.num_edges]
        span = float(r.max() - r.min()) if r.size > 1 else 0.0
        return self.cfg.bound.lam * (span if span > 0 else 1.0)  # equal rewards so far still leave cells to split

    def h_of(self, edges: np.ndarray) -> np.ndarray:
        """ĥ after `edges` (learned ĥ read now, as it moves with the search)."""
        if self.learned is None:
            return self.h[edges]
        d = self.h_depth[edges]
        return np.where(d >= 0, self.learned.values()[np.maximum(d, 0)], 0.0)

    def box_radius(self, depth: int) -> float:
        """Radius of a cell that is the whole unit box of the operator at `depth` (half its diagonal)."""
        return 0.5 * float(np.sqrt(np.sum(self.units[depth].weights)))

    def grafted(self, node: int) -> np.ndarray | None:
        """The unit κ that this skeleton's best prefix took at `node`'s depth, if it went that deep feasibly."""
        t, e = self.tree, self.tree.num_edges
        if e == 0:
            return None
        d = int(t.node_depth[node])
        edge = int(self.paths[int(np.argmax(self.ret[:e])), d])
        if edge < 0 or not t.edge_feasible[edge] or t.edge_node[edge] == node:
            return None
        return self.geometry.to_unit(np.array([d]), t.edge_kappa[edge][None])[0]

    def depth(self) -> np.ndarray:
        t = self.tree
        return t.node_depth[t.edge_node[: t.num_edges]] + 1

    def bounds(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Bounds `[n]` of the open prefixes, their last edges `[n]` (−1: the empty prefix), and the
        largest bound before dead ends (`dead_end`) replaced their continuations — dead ends make the
        bounds heuristic, so the certificate and pruning read that one."""
        t, e = self.tree, self.tree.num_edges
        if e == 0:
            return np.array([self.root_h]), np.array([-1]), self.root_h
        depth = self.depth()
        child = t.edge_child[:e]
        open_ = (child == NO_CHILD) | (t.node_num_edges[np.maximum(child, 0)] == 0)
        paths = self.paths[:e]
        weights = np.where(paths >= 0, self.gamma ** np.arange(self.horizon)[None, :], 0.0)
        slack = (
            np.sum(weights * self.radius[np.maximum(paths, 0)], axis=1) if self.cfg.bound.use_radius else np.zeros(e)
        )
        bound = self.ret[:e] + self.lam() * slack + self.gamma**depth * self.h_of(np.arange(e))
        top = float(bound[open_].max()) if open_.any() else -np.inf
        dead_nodes = self.dead_ends()
        if dead_nodes.size:
            open_ &= ~np.isin(t.edge_node[:e], dead_nodes)
            into = t.node_parent_edge[dead_nodes]
            tried = t.node_edges[dead_nodes]  # [D, W], NO_EDGE padded
            rewards = np.where(tried != NO_EDGE, t.edge_reward[np.maximum(tried, 0)], -np.inf)
            after = self.gamma ** t.node_depth[dead_nodes] * rewards.max(axis=1)
            bound[into] = self.ret[into] + after + self.lam() * slack[into]
            open_[into] = True
        edges = np.flatnonzero(open_)
        return bound[edges], edges, top

    def dead_ends(self) -> np.ndarray:
        """Nodes below the root whose κ tried, none feasible, are at least `dead_end` and `dead_end_scale`
        times the mean tries a node needed for its first feasible κ."""
        t = self.tree
        if not self.cfg.dead_ends.after:
            return np.zeros(0, np.int64)
        needed = self.cfg.dead_ends.scale * np.mean(self.first_feasible) if self.first_feasible else 0.0
        n = np.arange(1, t.num_nodes)
        return n[(t.node_num_edges[n] >= max(self.cfg.dead_ends.after, needed)) & (t.node_num_feasible[n] == 0)]

    def complete_best(self) -> float:
        t, e = self.tree, self.tree.num_edges
        done = t.edge_goal[:e] | (t.edge_feasible[:e] & (self.depth() >= self.horizon))
        return float(self.ret[:e][done].max()) if done.any() else -np.inf

    def plan_cut(self, edge: int) -> tuple[int, int, bool]:
        """Where to cut the prefix ending in `edge`: (node to add a κ at, generator edge, extend?)."""
        t = self.tree
        if edge < 0:
            return ROOT_INDEX, -1, True
        d = int(t.node_depth[t.edge_node[edge]]) + 1
        path = self.paths[edge, :d]
        child = int(t.edge_child[edge])
        can_extend = child != NO_CHILD and t.node_num_edges[child] == 0 and d < self.horizon
        share = (
            self.lam() * self.gamma ** np.arange(d) * self.radius[path] if self.cfg.bound.use_radius else np.zeros(d)
        )
        ahead = max(float(self.h_of(np.array([edge]))[0]), self.lam() * self.box_radius(d)) if can_extend else 0.0
        if can_extend and self.gamma**d * ahead >= share.max():
            return child, -1, True
        position = d - 1 - int(np.argmax(share[::-1]))  # ties go to the deepest κ
        generator = int(path[position])
        node = int(t.edge_node[generator])
        begin = archive_start(t, self.start, node, self.cfg.proposal.restart)
        siblings = t.node_edges[node, begin : t.node_num_edges[node]]
        if siblings.size == 0:  # a restarted climb's first draw is uniform
            return node, -1, False
        if self.cfg.refine == "best":  # the own cell where it ties with the best: equal values say nothing
            best = siblings[np.argmax(self.best_below[siblings])]
            generator = generator if self.best_below[generator] >= self.best_below[best] else int(best)
        if generator not in siblings:  # κ_t itself is forgotten: the climb's best since its restart
            generator = int(siblings[np.argmax(self.best_below[siblings])])
        return node, generator, False

    def add(self, nodes: np.ndarray, u: np.ndarray) -> None:
        """Evaluate unit-cube κ `u [m, kd]` at `nodes [m]` in one call and file the new prefixes."""
        t = self.tree
        m = len(nodes)
        size = batch_rows(self.evaluate, m, bucket(self.cfg.batch))
        depth = t.node_depth[nodes]
        kappa = self.geometry.from_unit(depth, np.clip(u, 0.0, 1.0))
        out = self.evaluate(self.states.gather(pad(nodes, size)), pad(depth, size).astype(np.int32), pad(kappa, size))
        out = jax.tree.map(lambda a: np.asarray(a)[:m], out)
        feasible, goal = out.feasible.astype(bool), out.goal.astype(bool)
        reward = out.reward.astype(np.float64)
        barren = np.unique(nodes[t.node_num_feasible[nodes] == 0])
        edges = t.add_edges(nodes, kappa, reward, feasible, goal)
        for node in barren[t.node_num_feasible[barren] > 0].tolist():
            tried = t.node_edges[node, : t.node_num_edges[node]]
            self.first_feasible.append(int(np.argmax(t.edge_feasible[tried])) + 1)
        self._reserve(t.num_edges)
        parent = t.node_parent_edge[nodes]
        has_parent = parent != NO_PARENT
        self.ret[edges] = np.where(has_parent, self.ret[np.maximum(parent, 0)], 0.0) + self.gamma**depth * reward
        self.paths[edges] = np.where(has_parent[:, None], self.paths[np.maximum(parent, 0)], -1)
        self.paths[edges, depth] = edges
        through = self.paths[edges]
        np.maximum.at(self.best_below, through[through >= 0], np.repeat(self.ret[edges], (through >= 0).sum(axis=1)))
        grow = feasible & ~goal
        after = nodes.copy()
        if grow.any():
            children = t.add_children(edges[grow])
            self.states.put(children, jax.tree.map(lambda a: a[grow], out.state))
            after[grow] = children
        # a learned ĥ is tight enough to lend an infeasible κ's cell the step it missed; a problem's
        # admissible one is loose, and would rank every infeasible cell with the feasible ones
        carries = ~goal & (depth + 1 < self.horizon) & (feasible | (self.learned is not None))
        self.h_depth[edges] = np.where(carries, depth + 1, -1)
        if self.heuristic is not None:
            h = np.asarray(self.heuristic(self.states.gather(after), depth + 1), np.float64).reshape(m)
            self.h[edges] = np.where(carries, h, 0.0)
        if self.learned is not None:
            self.learned.see(self.ret, self.paths, edges, depth)
        self.evaluations += m
        for node in np.unique(nodes).tolist():
            self._update_radii(node, edges[nodes == node])

    def _update_radii(self, node: int, new: np.ndarray) -> None:
        """Radii of `node`'s cells after its `new` edges joined. A cell changes only if a new point's
        bisector can reach it (‖p − x_i‖ / 2 < radius_i); nearest-sibling distances are kept per edge."""
        t = self.tree
        edges = t.node_edges[node, : t.node_num_edges[node]]
        depth = int(t.node_depth[node])
        unit = self.units[depth]
        points = self.geometry.to_unit(np.full(len(edges), depth), t.edge_kappa[edges])[:, : unit.dim]
        fresh = np.isin(edges, new)
        to_new = np.sqrt(np.sum(np.asarray(unit.weights) * (points[:, None] - points[None, fresh]) ** 2, -1))  # [n, k]
        to_new[fresh] = np.where(
            np.arange(len(edges))[fresh, None] == np.flatnonzero(fresh)[None, :], np.inf, to_new[fresh]
        )
        closest_new = to_new.min(axis=1)
        self.gap[edges] = np.where(fresh, np.inf, np.minimum(self.gap[edges], closest_new))
        if fresh.sum() < len(edges):
            old = ~fresh
            to_old = np.sqrt(np.sum(np.asarray(unit.weights) * (points[fresh][:, None] - points[None, old]) ** 2, -1))
            self.gap[edges[fresh]] = np.minimum(to_old.min(axis=1), closest_new[fresh])
        else:
            self.gap[edges[fresh]] = closest_new[fresh]
        stale = fresh | (closest_new / 2 < self.radius[edges])
        if unit.dim <= self.cfg.bound.exact_max_dim:
            self.radius[edges[stale]] = cells.exact_radii(unit, points, np.flatnonzero(stale))[stale]
        else:
            key = jax.random.fold_in(jax.random.key(self.index), t.num_edges)
            estimate = cells.radii(
                key, unit, points, exact_max_dim=-1, mc_samples=self.cfg.bound.mc_samples, nearest=self.gap[edges]
            )
            self.radius[edges[stale]] = estimate[stale]


def _back_up(tree: Tree, gamma: float) -> None:
    """Every edge's Q as the best return found below it (max backup, deepest first), so a searched tree
    carries the same values as VOOT's for the learning datasets."""
    e = tree.num_edges
    depth = tree.node_depth[tree.edge_node[:e]]
    q = tree.edge_reward[:e].astype(np.float64)
    best_below = np.full(tree.num_nodes, -np.inf)
    for d in range(int(depth.max(initial=-1)), -1, -1):
        at = np.flatnonzero(depth == d)
        child = tree.edge_child[at]
        has = child != NO_CHILD
        below = np.where(has, best_below[np.maximum(child, 0)], -np.inf)
        q[at] = np.where(np.isfinite(below), q[at] + gamma * below, q[at])
        np.maximum.at(best_below, tree.edge_node[at], q[at])
    tree.edge_q[:e] = tree.edge_mc[:e] = q


@functools.cache
def _unit_cached(dim: int, weights: tuple[float, ...]) -> Box:
    return Box([0.0] * dim, [1.0] * dim, weights=weights)


def _unit_box(dim: int, weights: np.ndarray) -> Box:
    """The unit cube of an operator with its metric; one object per distinct operator, so the jitted
    radius estimate compiles once per shape, not once per depth."""
    return _unit_cached(dim, tuple(float(w) for w in weights[:dim]))


def _cut_inputs(
    runs: list[_Skeleton], lanes: list[tuple], pool: int, size: int, omega: float, rng: np.random.Generator
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`_cut`'s arrays for a batch of `lanes` `(skeleton, node, generator edge, extend)`: every node's κ
    once as a window of one pool (grown past `pool` rows if need be), each lane's window and generator
    row, and whether it draws over the whole box (extending, no generator, or with probability ω)."""
    kd = max(r.tree.kappa_dim for r in runs)
    windows: dict[tuple[int, int], tuple[int, np.ndarray]] = {}  # (skeleton, node) -> its rows, once
    for s, node, *_ in lanes:
        if (s, node) not in windows:
            t = runs[s].tree
            edges = t.node_edges[node, runs[s].start.get(node, 0) : t.node_num_edges[node]]
            windows[(s, node)] = (sum(len(e) for _, e in windows.values()), edges)
    pool = max(pool, bucket(sum(len(e) for _, e in windows.values()), 16))
    points = np.zeros((pool, kd), np.float32)
    for (s, node), (at, edges) in windows.items():
        run = runs[s]
        depth = np.full(len(edges), run.tree.node_depth[node])
        points[at : at + len(edges), : run.tree.kappa_dim] = run.geometry.to_unit(depth, run.tree.edge_kappa[edges])
    start, count = np.zeros(size, np.int32), np.zeros(size, np.int32)
    generator = np.zeros(size, np.int32)
    extend = np.ones(size, bool)
    for j, (s, node, gen, ext) in enumerate(lanes):
        at, edges = windows[(s, node)]
        start[j], count[j] = at, len(edges)
        extend[j] = ext or gen < 0 or rng.random() < omega
        generator[j] = at + (int(np.flatnonzero(edges == gen)[0]) if gen >= 0 else 0)
    return pool, points, start, count, generator, extend


def _prune(runs: list[_Skeleton], done: int, incumbent: float, tolerance: float) -> None:
    """Prune each live skeleton whose best open bound falls below the best complete return."""
    for run in runs:
        if run.pruned is None:
            _, _, top = run.bounds()
            if top < incumbent - tolerance:
                run.pruned = {
                    "evaluations": done,
                    "best_bound": top,
                    "incumbent": incumbent,
                    "why": "best bound below the best complete return",
                }


def _result(
    runs: list[_Skeleton],
    best: float,
    best_at: tuple[int, int],
    history: np.ndarray,
    done: int,
    certificate: float | None,
    wall: float,
    built: compiles.Compiles,
) -> SearchResult:
    """The search's result: the best prefix's plan on its skeleton, every tree backed up."""
    budget = len(history)
    s, edge = best_at
    run = runs[s]
    t = run.tree
    path = [int(e) for e in run.paths[edge, : int(t.node_depth[t.edge_node[edge]]) + 1]] if edge >= 0 else []
    plan = [e for e in path if t.edge_feasible[e]]
    for r in runs:
        _back_up(r.tree, r.gamma)
    goal = any(r.tree.edge_goal[: r.tree.num_edges].any() for r in runs)
    status = "goal" if goal else ("feasible" if plan else "no feasible κ")
    return SearchResult(
        best_plan=[t.edge_kappa[e].copy() for e in plan],
        best_return=float(best),
        history=history,
        status=status,
        num_simulations=done,
        num_evaluations=done,
        num_infeasible=int(sum(np.sum(~r.tree.edge_feasible[: r.tree.num_edges]) for r in runs)),
        num_rollout_steps=0,
        num_screened=0,
        num_grafted=0,
        root_switches=[],
        root_backs=[],
        wall_s=wall,
        compile_s=built.seconds,
        num_compiles=built.compiled,
        num_cache_hits=built.cache_hits,
        tree=t,
        states=run.states.used(t.num_nodes),
        skeleton=s,
        certificate=certificate,
        pruned=[{"skeleton": r.index, **r.pruned} for r in runs if r.pruned is not None],
        evaluations_per_skeleton=[r.evaluations for r in runs],
        evaluations=np.minimum(np.arange(1, budget + 1), done),
    )


def search(
    problems: Problem | Sequence[Problem],
    budget: int,
    seed: int = 0,
    config: SequenceConfig | None = None,
    heuristic: Heuristic | None = None,
    **overrides,
) -> SearchResult:
    """Best-first sequence search on one skeleton or several sharing one queue, for `budget` evaluations.

    `heuristic(states, depth) -> [n]`: an admissible estimate of the return still to come from a batch
    of states after `depth` operators; by default each problem's own `heuristic`, else one learned from
    the search (always, with `learn_heuristic`).
    """
    cfg = parts.set_flat(config or SequenceConfig(), overrides, "sequence_search.search")
    cfg.validate()
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"sequence search: budget must be an integer >= 1, got {budget!r}")
    skeletons: list[Problem] = list(problems) if isinstance(problems, (list, tuple)) else [problems]  # pyright: ignore[reportAssignmentType] (a Problem is a Protocol, not a Sequence)
    if not skeletons:
        raise ValueError("sequence search: give at least one problem (skeleton)")
    given = (lambda p: None) if cfg.learn_heuristic else (lambda p: heuristic or getattr(p, "heuristic", None))
    runs = [_Skeleton(i, p, given(p), cfg) for i, p in enumerate(skeletons)]
    key = jax.random.key(seed)
    rng = np.random.default_rng(seed)  # which refinements draw over the whole box (ω)
    history = np.full(budget, -np.inf)
    best, best_at, incumbent = -np.inf, (0, -1), -np.inf
    done, certificate, reached = 0, None, False
    pool = bucket(budget, 16)  # a node holds at most one κ per evaluation
    admissible = all(r.learned is None for r in runs)
    exact = all(u.dim <= cfg.bound.exact_max_dim for r in runs for u in r.units.values())
    proven = cfg.bound.lam_units == "absolute" and exact and admissible
    with compiles.counting() as built:
        t0 = time.perf_counter()
        while done < budget and not (reached and cfg.stop_at_goal):
            live = [r for r in runs if r.pruned is None]
            open_ = [r.bounds() for r in live]
            bound = np.concatenate([b for b, _, _ in open_]) if live else np.zeros(0)
            if bound.size == 0:
                break
            owner = np.concatenate([np.full(len(b), r.index) for r, (b, _, _) in zip(live, open_, strict=True)])
            last = np.concatenate([e for _, e, _ in open_])
            top = max(t for _, _, t in open_)  # the stop reads the bounds that dead ends left alone
            if cfg.bound.use_radius and incumbent >= top - cfg.bound.tolerance:
                certificate = top - incumbent if proven else None
                break
            k = min(cfg.batch, budget - done, bound.size)
            order = np.argsort(-bound, kind="stable")[:k]
            chosen = [(float(bound[i]), int(owner[i]), int(last[i])) for i in order]
            lanes = [(s, *runs[s].plan_cut(e)) for _, s, e in chosen]
            m = len(lanes)
            size = bucket(m, cfg.batch)  # one lane count for the whole search
            pool, points, start, count, generator, extend = _cut_inputs(
                runs, lanes, pool, size, cfg.proposal.omega, rng
            )
            key, sub = jax.random.split(key)
            u = _cut(
                jax.random.split(sub, size),
                points,
                start,
                count,
                generator,
                extend,
                first_level=cfg.proposal.first_level,
            )
            u = np.array(u)
            for j, (s, node, _, ext) in enumerate(lanes):
                if ext and cfg.graft and (kappa := runs[s].grafted(node)) is not None:
                    u[j, : len(kappa)] = kappa
            for s in sorted({s for s, _, _, _ in lanes}):
                mine = [j for j, lane in enumerate(lanes) if lane[0] == s]
                run = runs[s]
                first = run.tree.num_edges
                run.add(np.asarray([lanes[j][1] for j in mine], np.int64), u[mine, : run.tree.kappa_dim])
                new = np.arange(first, run.tree.num_edges)
                for i, e in enumerate(new):
                    if run.ret[e] > best:
                        best, best_at = float(run.ret[e]), (s, int(e))
                    history[done + i] = best
                done += len(new)
                incumbent = max(incumbent, run.complete_best())
                reached |= bool(run.tree.edge_goal[new].any())
            if cfg.bound.use_radius and admissible:
                _prune(runs, done, incumbent, cfg.bound.tolerance)
    history[done:] = best
    return _result(runs, best, best_at, history, done, certificate, time.perf_counter() - t0 - built.seconds, built)
