"""VOOT: Monte-Carlo tree search with progressive widening and a VOO at every node (Kim et al. 2020).

SIMULATE follows Algorithm 2: from the root it selects existing κ until a node widens, then keeps
adding one new κ per depth down the fresh chain of nodes until a κ is infeasible (a dead end whose
reward is the return), a goal, or the depth limit (where the leaf value is 0 or a roll-out).

The Python driver owns the tree (`gtamp_jax.tree`); each iteration runs `batch` simulations at once:
their selections spread with virtual loss (`Tree.select_many`), and every depth of their expansions is one vmapped
proposer call and one jitted `vmap(problem.step)` over all of them. With `batch = 1` this is the
sequential algorithm, draw for draw.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import jax
import numpy as np

from gtamp_jax import compiles, fields, parts, proposers
from gtamp_jax.evaluate import StateTable, batch_rows, bucket, evaluator, pad
from gtamp_jax.parts import DeadEnds, Expansion, Learned, Proposal, RootSwitch, Selection, Widening
from gtamp_jax.problem import Padded, Problem, check, kappa_dim, padded
from gtamp_jax.rollout import rollout
from gtamp_jax.tree import NO_CHILD, ROOT_INDEX, Tree

if TYPE_CHECKING:  # the learned guides import the planners' parts; only their types are needed here
    from gtamp_jax.learning.guides import Guide, Prior

__all__ = [
    "PRESETS",
    "DeadEnds",
    "Expansion",
    "Learned",
    "Proposal",
    "RootSwitch",
    "SearchResult",
    "Selection",
    "VOOTConfig",
    "Widening",
    "preset",
    "search",
]


@dataclasses.dataclass(frozen=True)
class VOOTConfig(parts.Composed):
    """VOOT as parts (`gtamp_jax.parts`): what a node proposes, when it widens, how it selects and
    backs up, how a simulation expands, when the root switches, when a node is a dead end, and the
    learned guides. `batch`: simulations per iteration (K lanes, each evaluating one new κ);
    `stop_at_goal`: end at the first goal (`num_simulations` then counts what was spent); `shard`:
    split each batched evaluation over the JAX devices (the same answers).

    Build one from parts, `VOOTConfig(proposal=Proposal(omega=0.3))`, from flat names,
    `VOOTConfig.of(omega=0.3)` (a config's `options`), or from a preset, `preset("pw-uct", c=0.5)`.
    The defaults are the library's VOOT; `docs/design.md` says how each was chosen."""

    OWNER: ClassVar[str] = "VOOT"

    batch: int = 1
    proposal: Proposal = Proposal()
    widening: Widening = Widening()
    selection: Selection = Selection()
    expansion: Expansion = Expansion()
    root: RootSwitch = RootSwitch()
    dead_ends: DeadEnds = DeadEnds()
    learned: Learned = Learned()
    stop_at_goal: bool = False
    shard: bool = False

    def validate(self) -> None:
        fields.integer("VOOT", self, ("batch",), 1)
        fields.flag("VOOT", self, ("stop_at_goal", "shard"))
        for part in (
            self.expansion,
            self.root,
            self.dead_ends,
            self.widening,
            self.selection,
            self.proposal,
            self.learned,
        ):
            part.validate("VOOT")
        if self.expansion.attempts > 1 and self.proposal.kind == "doo":
            raise ValueError(
                "VOOT: attempts must be 1 with proposer 'doo' (it proposes one point per cell, its "
                "centre); use 'randdoo' to screen several points of a cell"
            )


PRESETS: dict[str, VOOTConfig] = {
    "voot": VOOTConfig(),  # the library's VOOT
    "voot-reference": VOOTConfig(  # the reference VOOT's driver
        proposal=Proposal(restart=0),
        widening=Widening(kind="reevaluate", widen_last=False),
        expansion=Expansion(graft=False),
    ),
    "pw-uct": VOOTConfig(  # uniform κ, |A(s)| ≤ δ·N(s), UCB
        proposal=Proposal(kind="uniform"),
        widening=Widening(alpha=1.0, delta=0.5, widen_last=False),
        selection=Selection(c=0.1),
        expansion=Expansion(graft=False),
    ),
    "doot": VOOTConfig(proposal=Proposal(kind="doo")),
    "randdoot": VOOTConfig(proposal=Proposal(kind="randdoo")),
    "uniform-tree": VOOTConfig(proposal=Proposal(kind="uniform")),  # the library's driver with uniform κ
}


def preset(name: str, **options: Any) -> VOOTConfig:
    """A named composition (`PRESETS`) with `options` on top: a baseline as it is published, so that a
    config cannot get half of one (PW-UCT needs its own widening, its UCB and no grafting together)."""
    if name not in PRESETS:
        raise ValueError(f"VOOT: unknown preset {name!r}; presets are {sorted(PRESETS)}")
    return PRESETS[name].replace(**options)


@dataclasses.dataclass(frozen=True)
class SearchResult:
    """`best_plan`: κ per depth of the best return found, its infeasible last κ left out (empty when
    nothing was feasible); `best_return` scores it as the reference does, that last κ's reward
    included. `history[i]`: best return after simulation i + 1."""

    best_plan: list[np.ndarray]
    best_return: float
    history: np.ndarray
    status: str  # "goal", "feasible" (no goal reached) or "no feasible κ"
    num_simulations: int
    num_evaluations: int  # transitions evaluated in the tree
    num_infeasible: int
    num_rollout_steps: int
    num_screened: int  # candidate κ screened (`attempts` > 1), the one kept included
    num_grafted: int  # transitions evaluated to continue fresh nodes with the best plan (`graft`)
    root_switches: list[int]  # simulations after which the root moved down
    root_backs: list[int]  # simulations after which a stalled root moved back up (`n_back`)
    wall_s: float  # search seconds, compiles excluded
    compile_s: float  # seconds JAX spent tracing, lowering and compiling programs (or reading them back)
    tree: Tree
    states: Any  # the node states, one row per tree node
    skeleton: int = 0  # which skeleton the best plan belongs to (sequence search)
    certificate: float | None = None  # open bound − best complete return when the search proved it
    pruned: list[dict] = dataclasses.field(default_factory=list)  # skeletons pruned: when and why
    evaluations_per_skeleton: list[int] = dataclasses.field(default_factory=list)
    evaluations: np.ndarray | None = None  # [simulations] evaluations spent after each simulation's batch
    first_goal: int | None = None  # simulations spent when a goal was first reached (None: never)
    best_ends: np.ndarray | None = None  # [simulations] the best path's last edge after each simulation (−1: none)
    fresh: np.ndarray | None = None  # [simulations] bool: the simulation evaluated a new κ
    seconds: np.ndarray | None = None  # [simulations] search seconds (compiles excluded) after each simulation's batch
    goal_plan: list[np.ndarray] = dataclasses.field(default_factory=list)  # the best-return plan that ends in a goal
    goal_return: float | None = None  # its return (None: no goal reached)
    num_compiles: int = 0  # programs XLA compiled during the search (0 once its shapes are compiled)
    num_cache_hits: int = 0  # programs read back from the persistent compilation cache instead

    @property
    def num_empty(self) -> int:
        """Simulations that evaluated no new κ (their walk re-used known edges to its end)."""
        return 0 if self.fresh is None else int(np.sum(~self.fresh))

    def save(self, path: str | Path) -> None:
        """The tree, its node states and the plan as one `.npz`, for learning from search."""
        extra = {f"state_{i}": leaf for i, leaf in enumerate(jax.tree.leaves(self.states))}
        extra["best_plan"] = np.asarray(self.best_plan, np.float32).reshape(len(self.best_plan), self.tree.kappa_dim)
        extra["best_return"] = np.asarray(self.best_return)
        self.tree.save(path, **extra)


class _Search:
    """One search's tree, node states, proposer and counters; `run` spends the budget."""

    def __init__(self, problem: Problem, seed: int, cfg: VOOTConfig, budget: int, guide=None, prior=None):
        self.problem, self.cfg, self.guide, self.prior = problem, cfg, guide, prior
        self.horizon = problem.horizon
        self.limit = min(cfg.expansion.max_depth or self.horizon, self.horizon)
        self.geometry: Padded = padded(problem)
        self.proposer = proposers.make(  # a node holds at most one κ per simulation: `budget` sizes its pool
            cfg.proposal, self.geometry, lanes=cfg.batch * cfg.expansion.attempts, pool=budget
        )
        self.evaluate = evaluator(problem, shard=cfg.shard)
        self.screen = evaluator(problem, shard=cfg.shard, method="screen") if cfg.expansion.attempts > 1 else None
        self.lanes = bucket(cfg.batch)  # jitted batches are padded to these sizes at least: one shape each
        self.candidates = bucket(cfg.batch * cfg.expansion.attempts)
        self.model = problem.estimated() if cfg.expansion.rollout_motion == "estimated" else problem  # pyright: ignore[reportAttributeAccessIssue] (checked in `search`)
        self.evaluate_model = evaluator(self.model, shard=cfg.shard)  # the roll-outs' step
        parts = getattr(problem, "parts", lambda depth: 1)
        self.parts = np.array([int(parts(t)) for t in range(self.horizon)], np.int64)
        self.tree = Tree(kappa_dim(problem))
        self.tree.add_root()
        self.states = StateTable(problem.init_state())
        self.key = jax.random.key(seed)
        self.built = compiles.Compiles()  # what the search compiled (`run` counts it)
        self.num_infeasible = self.num_rollout_steps = self.num_screened = 0
        self.first_feasible = [0, 0]  # over nodes that have a feasible κ: κ tried up to the first, nodes
        self.reopened = {}  # node -> its κ count when a κ of it was last lowered to a dead end's value
        self.reached_goal = False
        self.incumbent: list[np.ndarray] = []  # κ per depth of the best plan so far
        self.num_grafted = 0
        self.fresh: list[bool] = []  # per simulation: whether it evaluated a new κ

    # -- selection --------------------------------------------------------------------------------
    def _widenings(self, node: int, m: int) -> int:
        """How many of `m` simulations arriving at `node` together add a new κ there; the rest
        choose among its κ. Lanes at one node share their path, so only the count matters."""
        t, cfg = self.tree, self.cfg
        n = int(t.node_num_edges[node])
        if n == 0 or t.node_num_feasible[node] == 0:  # selecting a dead end teaches nothing
            return m
        held = n - self.reopened.get(node, 0)  # a node whose κ led into a dead end gets a fresh width
        room = max(cfg.widening.max_width - held, 0) if cfg.widening.max_width else m
        if cfg.widening.kind == "seed":
            visits, pending = int(t.node_visits[node]), 0
            while (
                pending < min(m, room) and n + pending <= cfg.widening.delta * (visits + pending) ** cfg.widening.alpha
            ):
                pending += 1
            return pending
        if not t.edge_feasible[t.node_edges[node, n - 1]]:
            return min(m, room)
        limit = cfg.widening.w * cfg.widening.decay ** int(t.node_depth[node])
        reevals, pending = int(t.node_reevals[node]), 0
        for _ in range(m):
            if cfg.widening.max_width and held + pending >= cfg.widening.max_width:
                break
            if reevals < limit:
                reevals += 1
            else:
                reevals = 0
                pending += 1
        t.node_reevals[node] = reevals
        return pending

    def _descend(self, root: int, k: int) -> list[list]:
        """Select `k` simulations from `root` down to where each expands, all lanes one depth at a
        time: `[node, path, "expand" | "leaf" | "end"]` per lane. Lanes at one node first take
        the widenings the rule allows, then share out the existing κ with `Tree.select_many`."""
        t, cfg = self.tree, self.cfg
        lanes = [[root, [], "expand"] for _ in range(k)]
        groups = {root: list(range(k))}
        while groups:
            below: dict[int, list[int]] = {}
            for node, members in groups.items():
                if t.node_depth[node] >= self.limit:
                    for i in members:
                        lanes[i][2] = "leaf"
                    continue
                choosing = members[self._widenings(node, len(members)) :]
                if not choosing:
                    continue
                chosen = t.select_many(node, len(choosing), cfg.selection.c, cfg.selection.virtual_loss)
                children = t.edge_child[chosen].tolist()
                for i, edge, child in zip(choosing, chosen.tolist(), children, strict=True):
                    lane = lanes[i]
                    lane[1].append(edge)
                    lane[0] = child
                    if child == NO_CHILD:
                        lane[2] = "end"
                    else:
                        below.setdefault(child, []).append(i)
            groups = below
        if cfg.widening.widen_last:
            self._widen_passed(lanes)
        return lanes

    def _widen_passed(self, lanes: list[list]) -> None:
        """A walk that would try nothing new widens a node it passed instead (`widen_last`): its last, or
        with "spread" the node of its path furthest behind its allowance once that last one is taken."""
        t, cfg = self.tree, self.cfg
        spread = cfg.widening.widen_at == "spread" and cfg.widening.kind == "seed"
        adds: dict[int, int] = {}  # node -> κ this batch's walks already add there
        for lane in lanes:
            if lane[2] != "expand" and lane[1]:
                last, path = int(t.edge_node[lane[1][-1]]), lane[1]
                if spread and last in adds:
                    last, path = self._behind(path, adds)
                if (
                    not cfg.widening.max_width
                    or t.node_num_edges[last] - self.reopened.get(last, 0) < cfg.widening.max_width
                ):
                    lane[0], lane[1], lane[2] = last, path[:-1], "expand"
                    adds[last] = adds.get(last, 0) + 1

    def _behind(self, path: list[int], adds: dict[int, int]) -> tuple[int, list[int]]:
        """The node of `path` furthest behind its widening allowance, counting the κ the batch already
        adds (`adds`), the deepest of ties; and the path down to its edge."""
        t, cfg = self.tree, self.cfg
        on = t.edge_node[np.asarray(path)]
        held = t.node_num_edges[on] + np.asarray([adds.get(int(v), 0) for v in on])
        ratio = held / (cfg.widening.delta * np.maximum(t.node_visits[on], 1) ** cfg.widening.alpha)
        at = len(on) - 1 - int(np.argmin(ratio[::-1]))
        return int(on[at]), path[: at + 1]

    # -- expansion ----------------------------------------------------------------------------------
    def _propose(self, nodes: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """The unit-cube κ `[m, kd]` each of `nodes` adds: the proposer's (or, with probability 1 − p,
        the guide's); with `attempts` > 1 the candidates screened part by part (`_screened`)."""
        t, cfg, a = self.tree, self.cfg, self.cfg.expansion.attempts
        m = len(nodes)
        self.key, k_ask = jax.random.split(self.key)
        if a == 1:
            u = self.proposer.propose(k_ask, t, nodes, depth)
        else:
            u = self.proposer.propose_many(k_ask, t, nodes, depth, a).reshape(m * a, -1)
        rows, rows_depth = np.repeat(nodes, a), np.repeat(depth, a)
        if self.guide is not None and cfg.learned.p < 1.0:
            self.key, k_mix, k_guide = jax.random.split(self.key, 3)
            guided = np.asarray(jax.random.uniform(k_mix, (max(m * a, self.candidates),)))[: m * a] >= cfg.learned.p
            if guided.any():
                g = self.guide.propose(k_guide, self.states.gather(rows[guided]), rows_depth[guided])
                u = u.copy()
                u[guided] = np.asarray(g)[:, : u.shape[1]]
        u = np.clip(u, 0.0, 1.0)
        return u if a == 1 else self._screened(self.states.gather(nodes), depth, u.reshape(m, a, -1))

    def _screened(self, states: Any, depth: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """One κ `[m, kd]` per state of the batch `states [m]` from its candidates `cand [m, a, kd]`, part
        by part: the parts that pass are kept, and the next part is the first candidate's that passes
        after them — so each part of a multi-part operator (a k-place's boxes) gets its own `a` tries."""
        screen = self.screen
        if screen is None:  # `attempts = 1`: the first candidate is the κ
            return cand[:, 0]
        m, a, kd = cand.shape
        parts = self.parts[depth]
        width = self.geometry.used[depth].sum(1) // parts
        chosen, fixed = cand[:, 0].copy(), np.zeros(m, np.int64)
        open_ = np.ones(m, bool)
        for _ in range(int(parts.max())):
            rows = np.flatnonzero(open_)
            if not len(rows):
                break
            keep = np.arange(kd)[None, None] < (fixed[rows] * width[rows])[:, None, None]
            trial = np.where(keep, chosen[rows, None], cand[rows]).reshape(len(rows) * a, kd)
            size = batch_rows(screen, len(trial), self.candidates)
            at = np.repeat(depth[rows], a)
            index = pad(np.repeat(rows, a), size)
            passed = screen(
                jax.tree.map(lambda x, i=index: x[i], states),
                pad(at, size).astype(np.int32),
                pad(self.geometry.from_unit(at, trial), size),
            )
            self.num_screened += len(trial)
            passed = np.asarray(passed)[: len(trial)].reshape(len(rows), a)
            best = np.argmax(passed, axis=1)  # the first of the most parts passed
            got = passed[np.arange(len(rows)), best]
            chosen[rows] = trial.reshape(len(rows), a, kd)[np.arange(len(rows)), best]
            open_[rows] = (got > fixed[rows]) & (got < parts[rows])
            fixed[rows] = got
        return chosen

    def _evaluate(self, nodes: np.ndarray, kappa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """κ `[m, kd]` tried at `nodes` in one call, added as edges; returns the edges and their children
        (`NO_CHILD` where infeasible or a goal)."""
        t = self.tree
        m = len(nodes)
        size = batch_rows(self.evaluate, m, self.lanes)
        depth = t.node_depth[nodes]
        out = self.evaluate(self.states.gather(pad(nodes, size)), pad(depth, size).astype(np.int32), pad(kappa, size))
        out = jax.tree.map(lambda a: np.asarray(a)[:m], out)
        feasible, goal = out.feasible.astype(bool), out.goal.astype(bool)
        edges = t.add_edges(nodes, kappa, out.reward.astype(np.float64), feasible, goal)
        self.num_infeasible += int(np.sum(~feasible))
        self.reached_goal |= bool(goal.any())
        children = np.full(m, NO_CHILD, np.int64)
        grow = feasible & ~goal
        if grow.any():
            children[grow] = t.add_children(edges[grow])
            self.states.put(children[grow], jax.tree.map(lambda a: a[grow], out.state))
        return edges, children

    def _expand(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One new κ at each of `nodes`, proposed and evaluated in one call each; returns the edges and
        their children."""
        t = self.tree
        depth = t.node_depth[nodes]
        u = self._propose(nodes, depth)
        barren = np.unique(nodes[t.node_num_feasible[nodes] == 0]) if self.cfg.dead_ends.scale else nodes[:0]
        edges, children = self._evaluate(nodes, self.geometry.from_unit(depth, u))
        for node in barren[t.node_num_feasible[barren] > 0]:
            row = t.node_edges[node, : t.node_num_edges[node]]
            self.first_feasible[0] += int(np.argmax(t.edge_feasible[row])) + 1
            self.first_feasible[1] += 1
        self.proposer.added(nodes, edges)
        if self.prior is not None:
            unit = np.where(self.geometry.used[depth], u, 0.0).astype(np.float32)
            t.set_prior(edges, np.asarray(self.prior.value(self.states.gather(nodes), depth, unit), np.float64))
        return edges, children

    def _graft(self, lanes: list[list]) -> None:
        """Lanes that end at a fresh node continue down with the best plan's κ of each depth below, each
        evaluated from the lane's own state and kept as the fresh node's first edge (`graft`), until a κ
        fails, a goal, the depth limit or the end of the best plan."""
        t = self.tree
        going = [lane for lane in lanes if lane[2] == "leaf" and t.node_num_edges[lane[0]] == 0]
        while True:
            going = [lane for lane in going if t.node_depth[lane[0]] < min(self.limit, len(self.incumbent))]
            if not going:
                return
            nodes = np.asarray([lane[0] for lane in going], np.int64)
            edges, children = self._evaluate(nodes, np.stack([self.incumbent[d] for d in t.node_depth[nodes]]))
            self.num_grafted += len(nodes)
            for lane, edge, child in zip(going, edges.tolist(), children.tolist(), strict=True):
                lane[1] = lane[1] + [edge]
                lane[0] = child
                if child == NO_CHILD:
                    lane[2] = "end"
            going = [lane for lane in going if lane[2] == "leaf"]

    def _leaf_values(self, nodes: np.ndarray) -> np.ndarray:
        """Roll-out returns `[m]` from `nodes` at the depth limit (zeros without roll-outs)."""
        if not self.cfg.expansion.rollout or len(nodes) == 0:
            return np.zeros(len(nodes))
        if self.screen is not None or self.model is not self.problem:
            return self._host_rollout(nodes)
        size = max(bucket(len(nodes)), self.lanes)
        self.key, k_roll = jax.random.split(self.key)
        depth = self.tree.node_depth[nodes].astype(np.int32)
        values = rollout(
            self.problem,
            self.cfg.expansion.rollout,
            self.geometry,
            jax.random.split(k_roll, size),
            self.states.gather(pad(nodes, size)),
            pad(depth, size),
        )
        self.num_rollout_steps += int(np.sum(np.minimum(self.cfg.expansion.rollout, self.horizon - depth)))
        return np.asarray(values, np.float64)[: len(nodes)]

    def _host_rollout(self, nodes: np.ndarray) -> np.ndarray:
        """`_leaf_values` step by step on the host: each step's κ screened from `attempts` uniform
        candidates (`_screened`) and evaluated by `self.model`, all live roll-outs in one call."""
        cfg, m = self.cfg, len(nodes)
        states = self.states.gather(nodes)
        depth = self.tree.node_depth[nodes].astype(np.int64)
        alive = depth < self.horizon
        total, scale = np.zeros(m), np.ones(m)
        for _ in range(cfg.expansion.rollout):
            rows = np.flatnonzero(alive)
            if not len(rows):
                break
            self.key, k_draw = jax.random.split(self.key)
            at = jax.tree.map(lambda x, r=rows: x[r], states)
            shape = (max(len(rows), self.lanes), cfg.expansion.attempts, self.tree.kappa_dim)
            cand = np.asarray(jax.random.uniform(k_draw, shape))[: len(rows)]
            u = self._screened(at, depth[rows], cand)
            size = batch_rows(self.evaluate_model, len(rows), self.lanes)
            out = self.evaluate_model(
                jax.tree.map(lambda x, n=size: pad(x, n), at),
                pad(depth[rows], size).astype(np.int32),
                pad(self.geometry.from_unit(depth[rows], u), size),
            )
            out = jax.tree.map(lambda x, n=rows.size: np.asarray(x)[:n], out)
            self.num_rollout_steps += len(rows)
            total[rows] += scale[rows] * out.reward
            scale[rows] *= self.problem.discount
            go_on = out.feasible.astype(bool) & ~out.goal.astype(bool)
            for leaf, new in zip(jax.tree.leaves(states), jax.tree.leaves(out.state), strict=True):
                leaf[rows[go_on]] = new[go_on]
            depth[rows[go_on]] += 1
            alive[rows] = go_on & (depth[rows] < self.horizon)
        return total

    def simulate(self, root: int, k: int) -> list[tuple[list[int], float]]:
        """`k` simulations from `root` at once; returns each one's path and leaf value, backed up."""
        t = self.tree
        lanes = self._descend(root, k)
        active = [i for i, lane in enumerate(lanes) if lane[2] == "expand"]
        self.fresh.extend(lane[2] == "expand" for lane in lanes)
        while active:
            nodes = np.asarray([lanes[i][0] for i in active], np.int64)
            edges, children = self._expand(nodes)
            still = []
            for j, i in enumerate(active):
                lanes[i][1] = lanes[i][1] + [int(edges[j])]
                child = int(children[j])
                lanes[i][0] = child
                if child == NO_CHILD:
                    lanes[i][2] = "end"
                elif t.node_depth[child] >= self.limit or self.cfg.expansion.kind == "single":
                    lanes[i][2] = "leaf"
                else:
                    still.append(i)
            active = still
        if self.cfg.expansion.graft:
            self._graft(lanes)
        at_leaf = [i for i, lane in enumerate(lanes) if lane[2] == "leaf" and t.node_depth[lane[0]] < self.horizon]
        values = np.zeros(k)
        values[at_leaf] = self._leaf_values(np.asarray([lanes[i][0] for i in at_leaf], np.int64))
        paths = [path for _, path, _ in lanes]
        t.backup_many(
            paths,
            values,
            self.problem.discount,
            self.cfg.selection.backup,
            self.cfg.learned.q_blend,
            self.cfg.learned.q_schedule,
        )
        if self.cfg.dead_ends.after and self.cfg.selection.backup == "max":
            ends = {int(t.edge_node[p[-1]]) for p in paths if p and not t.edge_feasible[p[-1]]}
            threshold = self.cfg.dead_ends.after
            tries, nodes_with = self.first_feasible
            if self.cfg.dead_ends.scale and nodes_with:
                threshold = max(threshold, self.cfg.dead_ends.scale * tries / nodes_with)
            for node in ends:
                if t.node_num_feasible[node] == 0 and t.node_num_edges[node] >= threshold:
                    for _ in range(t.revalue_dead_end(node, self.problem.discount)):
                        node = int(t.edge_node[t.node_parent_edge[node]])
                        self.reopened[node] = int(t.node_num_edges[node])
        return list(zip(paths, values, strict=True))

    def _searched(self, root: int) -> bool:
        """Whether the root has sent at least as many simulations below its κ as one simulation at a
        time must have by the time it holds `n_switch` feasible κ (the widening rule's least: seed
        widening `((n_switch − 1)/δ)^(1/α) − n_switch`, re-evaluation `(n_switch − 1)·⌈w·decay^depth⌉`).
        A batch widens a fresh root with all its lanes at once and, without this, would switch before
        any of its children were searched; with one lane it always holds."""
        t, cfg = self.tree, self.cfg
        if cfg.batch == 1:
            return True
        if cfg.widening.kind == "seed":
            least = ((cfg.root.n_switch - 1) / cfg.widening.delta) ** (1.0 / cfg.widening.alpha) - cfg.root.n_switch
        else:
            least = (cfg.root.n_switch - 1) * math.ceil(cfg.widening.w * cfg.widening.decay ** int(t.node_depth[root]))
        return int(t.node_visits[root]) - int(t.node_num_edges[root]) >= least

    # -- the loop -----------------------------------------------------------------------------------
    def plan_return(self, path: list[int]) -> float:
        g = 0.0
        for edge in reversed(path):
            g = float(self.tree.edge_reward[edge]) + self.problem.discount * g
        return g

    def run(self, budget: int) -> SearchResult:
        """Spend `budget` simulations, counting what JAX compiles meanwhile (`compiles.counting`)."""
        with compiles.counting() as self.built:
            return self._spend(budget)

    def _spend(self, budget: int) -> SearchResult:
        t, cfg = self.tree, self.cfg
        history = np.full(budget, -np.inf)
        spent = np.zeros(budget, np.int64)
        ends = np.full(budget, -1, np.int64)
        seconds = np.zeros(budget)
        best_return, best_path = -np.inf, []
        goal_return, goal_path = -np.inf, []  # a goal may score below a longer plan that reaches none
        root, prefix, switches, backs = ROOT_INDEX, [], [], []
        done, first_goal, stalled, in_a_row = 0, None, 0, 0
        t0 = time.perf_counter()
        while done < budget:
            k = min(cfg.batch, budget - done)
            stalled += k
            for i, (path, _) in enumerate(self.simulate(root, k)):
                value = self.plan_return(prefix + path)
                if path and value > best_return:
                    stalled = in_a_row = 0
                    best_return, best_path = value, prefix + path
                    self.incumbent = [t.edge_kappa[e] for e in best_path if t.edge_feasible[e]]
                if path and t.edge_goal[path[-1]] and value > goal_return:
                    goal_return, goal_path = value, prefix + path
                history[done + i] = best_return
                ends[done + i] = best_path[-1] if best_path else -1
            spent[done : done + k] = t.num_edges
            seconds[done : done + k] = time.perf_counter() - t0 - self.built.seconds
            done += k
            if self.reached_goal and first_goal is None:
                first_goal = done
            if self.reached_goal and cfg.stop_at_goal:
                break
            if cfg.root.n_back and prefix and stalled >= cfg.root.n_back:
                levels = min(len(prefix), in_a_row + 1)  # each further stall in a row undoes one level more
                gone, prefix = prefix[-levels], prefix[:-levels]
                t.edge_q[gone] = -np.inf
                root, stalled, in_a_row = int(t.edge_node[gone]), 0, in_a_row + 1
                backs.append(done)
            if cfg.root.n_switch and done < budget:
                n = int(t.node_num_edges[root])
                edges = t.node_edges[root, :n]
                grown = edges[(t.edge_child[edges] != NO_CHILD) & np.isfinite(t.edge_q[edges])]
                if len(grown) and int(t.edge_feasible[edges].sum()) >= cfg.root.n_switch and self._searched(root):
                    best = int(grown[np.argmax(t.edge_q[grown])])
                    prefix, root, stalled = prefix + [best], int(t.edge_child[best]), 0
                    switches.append(done)
        wall = time.perf_counter() - t0 - self.built.seconds
        plan = [e for e in best_path if t.edge_feasible[e]]
        status = "goal" if self.reached_goal else ("feasible" if plan else "no feasible κ")
        history, spent, ends, seconds = history[:done], spent[:done], ends[:done], seconds[:done]
        return SearchResult(
            best_plan=[t.edge_kappa[e].copy() for e in plan],
            best_return=float(best_return),
            history=history,
            status=status,
            num_simulations=done,
            num_evaluations=t.num_edges,
            num_infeasible=self.num_infeasible,
            num_rollout_steps=self.num_rollout_steps,
            num_screened=self.num_screened,
            num_grafted=self.num_grafted,
            root_switches=switches,
            root_backs=backs,
            wall_s=wall,
            compile_s=self.built.seconds,
            num_compiles=self.built.compiled,
            num_cache_hits=self.built.cache_hits,
            tree=t,
            states=self.states.used(t.num_nodes),
            evaluations=spent,
            first_goal=first_goal,
            best_ends=ends,
            fresh=np.asarray(self.fresh, bool),
            seconds=seconds,
            goal_plan=[t.edge_kappa[e].copy() for e in goal_path],
            goal_return=float(goal_return) if goal_path else None,
        )


def search(
    problem: Problem,
    budget: int,
    seed: int = 0,
    config: VOOTConfig | None = None,
    guide: Guide | None = None,
    prior: Prior | None = None,
    **overrides: Any,
) -> SearchResult:
    """Run `budget` simulations of VOOT on `problem`; `overrides` replace fields of `config`.

    `guide` / `prior`: a proposal source and a value prior (`gtamp_jax.learning.guides`); the config's
    `sampler` / `q_model` checkpoint paths load learned ones."""
    cfg = parts.set_flat(config or VOOTConfig(), overrides, "voot.search")
    cfg.validate()
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"VOOT: budget must be an integer >= 1, got {budget!r}")
    check(problem)
    if cfg.expansion.attempts > 1 and not callable(getattr(problem, "screen", None)):
        raise ValueError(
            f"VOOT: attempts={cfg.expansion.attempts} needs problem.screen(state, depth, kappa) -> bool (a cheap "
            f"necessary condition of feasibility); {type(problem).__name__} has none, so use attempts=1"
        )
    if cfg.expansion.rollout_motion == "estimated" and not callable(getattr(problem, "estimated", None)):
        raise ValueError(
            f"VOOT: rollout_motion='estimated' needs problem.estimated() -> Problem (the problem with its "
            f"motions estimated); {type(problem).__name__} has none, so use rollout_motion='checked'"
        )
    if cfg.learned.sampler or cfg.learned.q_model:
        from gtamp_jax.learning.guides import load_guides

        loaded = load_guides(problem, cfg.learned.sampler, cfg.learned.q_model)
        guide, prior = guide or loaded[0], prior or loaded[1]
    if guide is not None and cfg.proposal.kind not in ("voo", "uniform"):
        raise ValueError(
            f"VOOT: a guide mixes with the 'voo' or 'uniform' proposer, not {cfg.proposal.kind!r} "
            "(a partition proposer owns the cells of its κ)"
        )
    return _Search(problem, seed, cfg, budget, guide, prior).run(budget)
