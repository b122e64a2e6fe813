"""VOOT: Monte-Carlo tree search with progressive widening and a VOO at every node (seed §2.1.1, §3.1).

The Python driver owns the tree (`gtamp_jax.tree`); each iteration selects `batch` leaves with
virtual loss, asks every leaf's proposer in one vmapped call, evaluates every transition in one
jitted `vmap(problem.step)`, and backs the returns up. An infeasible κ is a dead end: its reward is
the return and nothing recurses below it (§3.1).

Proposers work on κ normalised to the unit cube of its depth's box, so nodes of different
operators share one vmapped proposal call; entries past an operator's width are set to 0 and,
being 0 for every archived κ, do not change any Voronoi cell.
"""
from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.problem import Problem
from gtamp_jax.spaces import Box
from gtamp_jax.tree import NO_CHILD, ROOT_INDEX, Tree
from gtamp_jax.voo import VOO, VOOState

__all__ = ["VOOTConfig", "SearchResult", "search"]


@dataclasses.dataclass(frozen=True)
class VOOTConfig:
    """`widening`: "seed" adds a κ when `|A(s)| ≤ δ·N(s)` (Algorithm 2). `c`: UCB weight among
    existing κ (0 is greedy). `backup`: "max" (deterministic problems) or "mean" (Algorithm 2).
    `proposer`: "voo" or "uniform" (PW-UCT). `max_width`: most κ a node may hold (proposer archives
    are padded to power-of-two widths, so compiles stay few as nodes widen)."""

    batch: int = 1
    widening: Literal["seed"] = "seed"
    delta: float = 0.5
    c: float = 0.0
    backup: Literal["max", "mean"] = "max"
    proposer: Literal["voo", "uniform"] = "voo"
    omega: float = 0.3
    virtual_loss: float = 1.0
    max_width: int = 64

    def validate(self) -> None:
        if not isinstance(self.batch, int) or self.batch < 1:
            raise ValueError(f"VOOT: batch must be an integer >= 1, got {self.batch!r}")
        if not self.delta > 0:
            raise ValueError(f"VOOT: delta must be > 0, got {self.delta!r}")
        if self.c < 0:
            raise ValueError(f"VOOT: c must be >= 0, got {self.c!r}")
        if self.backup not in ("max", "mean"):
            raise ValueError(f"VOOT: backup must be 'max' or 'mean', got {self.backup!r}")
        if self.proposer not in ("voo", "uniform"):
            raise ValueError(f"VOOT: proposer must be 'voo' or 'uniform', got {self.proposer!r}")
        if not 0.0 <= self.omega <= 1.0:
            raise ValueError(f"VOOT: omega must be in [0, 1], got {self.omega!r}")


@dataclasses.dataclass(frozen=True)
class SearchResult:
    best_plan: list[np.ndarray]  # κ per depth of the best return found (empty if nothing feasible)
    best_return: float
    history: np.ndarray  # [simulations] best return after each simulation
    status: str  # "goal", "feasible" (no goal reached) or "no feasible κ"
    num_simulations: int
    num_infeasible: int
    wall_s: float
    compile_s: float
    tree: Tree


@functools.partial(jax.jit, static_argnames=("omega",))
def _propose(keys: jax.Array, points: jax.Array, values: jax.Array, count: jax.Array, omega: float) -> jax.Array:
    """One VOO proposal `[K, kd]` per node from its archive `points [K, W, kd]` (unit cube), `values [K, W]`."""
    voo = VOO(Box([0.0] * points.shape[2], [1.0] * points.shape[2]), omega=omega, capacity=points.shape[1])

    def one(key, p, v, n):
        return voo.ask(key, voo.init()._replace(points=p, values=v, count=n), 1)[0][0]

    return jax.vmap(one)(keys, points, values, count)


_EVALUATORS: dict = {}


def _evaluator(problem: Problem):
    """`jit(vmap(problem.step))`, kept per problem so that repeated searches compile once."""
    try:
        return _EVALUATORS.setdefault(problem, jax.jit(jax.vmap(problem.step)))
    except TypeError:  # an unhashable problem gets a fresh one
        return jax.jit(jax.vmap(problem.step))


def _timed(fn, *args, **kwargs):
    """`fn(*args)` and the seconds it took if it had to compile, else 0."""
    before = fn._cache_size()
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kwargs))
    return out, (time.perf_counter() - t0 if fn._cache_size() > before else 0.0)


class _StateTable:
    """Node states as one pytree of NumPy arrays `[capacity, ...]` indexed by node id, doubling when full."""

    def __init__(self, root_state: Any, capacity: int = 256):
        self.rows = jax.tree.map(lambda a: np.repeat(np.asarray(a)[None], capacity, axis=0), root_state)

    def gather(self, nodes: np.ndarray) -> Any:
        return jax.tree.map(lambda a: a[nodes], self.rows)

    def put(self, nodes: np.ndarray, states: Any) -> None:
        need = int(nodes.max()) + 1
        size = jax.tree.leaves(self.rows)[0].shape[0]
        if need > size:
            grow = max(2 * size, need)
            self.rows = jax.tree.map(lambda a: np.concatenate([a, np.repeat(a[:1], grow - size, axis=0)]), self.rows)
        for table, value in zip(jax.tree.leaves(self.rows), jax.tree.leaves(states)):
            table[nodes] = value


def search(problem: Problem, budget: int, seed: int = 0, config: VOOTConfig | None = None, **overrides) -> SearchResult:
    """Run `budget` simulations of VOOT on `problem`; `overrides` replace fields of `config`."""
    cfg = dataclasses.replace(config or VOOTConfig(), **overrides)
    cfg.validate()
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"VOOT: budget must be an integer >= 1, got {budget!r}")
    if not 0.0 <= problem.discount <= 1.0:
        raise ValueError(f"VOOT: problem.discount must be in [0, 1], got {problem.discount!r}")
    kd = problem.kappa_dim
    horizon = problem.horizon
    lo = np.zeros((horizon, kd), np.float32)
    width = np.ones((horizon, kd), np.float32)
    used = np.zeros((horizon, kd), bool)
    for t in range(horizon):
        box: Box = problem.space(t)
        lo[t, : box.dim], width[t, : box.dim], used[t, : box.dim] = box.lo, box.hi - box.lo, True

    omega = 1.0 if cfg.proposer == "uniform" else float(cfg.omega)
    init_state = problem.init_state()
    evaluate = _evaluator(problem)

    tree = Tree(kd)
    tree.add_root()
    states = _StateTable(init_state)
    key = jax.random.key(seed)
    history = np.full(budget, -np.inf)
    best_return, best_path, reached_goal = -np.inf, [], False
    done = num_infeasible = 0
    compile_s = 0.0
    t0 = time.perf_counter()
    while done < budget:
        k = min(cfg.batch, budget - done)
        leaves, paths, pending_at = [], [], {}
        for _ in range(k):
            node, path = ROOT_INDEX, []
            while True:
                if tree.node_depth[node] >= horizon:
                    break
                n_edges = int(tree.node_num_edges[node])
                pending = pending_at.get(node, 0)
                widen = n_edges + pending <= cfg.delta * (tree.node_visits[node] + pending)
                if n_edges == 0 or (n_edges + pending < cfg.max_width and widen):
                    break
                edge = tree.select(node, cfg.c, cfg.virtual_loss)
                path.append(edge)
                child = int(tree.edge_child[edge])
                if child == NO_CHILD:
                    node = -1
                    break
                node = child
            leaves.append(node)
            pending_at[node] = pending_at.get(node, 0) + 1
            paths.append(path)
            tree.add_virtual(path)
        expand = [i for i, node in enumerate(leaves) if node >= 0 and tree.node_depth[node] < horizon]
        returns = {i: 0.0 for i in range(k) if i not in expand}
        if expand:
            nodes = np.asarray([leaves[i] for i in expand])
            m = len(nodes)
            bucket = 1 << (m - 1).bit_length()
            table, mask = tree.edges_of(nodes)
            wide = max(16, 1 << (int(tree.node_num_edges[nodes].max()) - 1).bit_length())
            table, mask = table[:, :wide], mask[:, :wide]
            depth = tree.node_depth[nodes]
            points = np.full((bucket, wide, kd), np.nan, np.float32)
            values = np.full((bucket, wide), -np.inf, np.float32)
            pad = np.where(mask, table, 0)
            rows = (tree.edge_kappa[pad] - lo[depth][:, None]) / width[depth][:, None]
            points[:m, : table.shape[1]] = np.where(mask[..., None], rows, np.nan)
            points[:m] = np.where(used[depth][:, None, :] | np.isnan(points[:m]), points[:m], 0.0)
            values[:m, : table.shape[1]] = np.where(mask, tree.edge_q[pad], -np.inf)
            count = np.zeros(bucket, np.int32)
            count[:m] = tree.node_num_edges[nodes]
            key, k_ask = jax.random.split(key)
            u, spent = _timed(_propose, jax.random.split(k_ask, bucket), points, values, count, omega=omega)
            compile_s += spent
            u = np.asarray(u)[:m]
            u = np.where(used[depth], u, 0.0)
            kappa = (lo[depth] + u * width[depth]).astype(np.float32)
            fill = np.concatenate([nodes, np.full(bucket - m, nodes[0])])
            batch_states = states.gather(fill)
            padded_depth = np.concatenate([depth, np.full(bucket - m, depth[0])]).astype(np.int32)
            padded_kappa = np.concatenate([kappa, np.repeat(kappa[:1], bucket - m, axis=0)])
            out, spent = _timed(evaluate, batch_states, padded_depth, padded_kappa)
            compile_s += spent
            out = jax.tree.map(lambda a: np.asarray(a)[:m], out)
            reward = out.reward.astype(np.float64)
            feasible, goal = out.feasible, out.goal
            edges = tree.add_edges(nodes, kappa, reward, feasible, goal)
            num_infeasible += int(np.sum(~feasible))
            grow = feasible & ~goal
            if grow.any():
                children = tree.add_children(edges[grow])
                states.put(children, jax.tree.map(lambda a: a[grow], out.state))
            for j, i in enumerate(expand):
                paths[i] = paths[i] + [int(edges[j])]
                reached_goal |= bool(goal[j])
        for i in range(k):
            tree.add_virtual(paths[i], -1)
            value = tree.backup(paths[i], returns.get(i, 0.0), problem.discount, cfg.backup)
            if paths[i] and value > best_return:
                best_return, best_path = value, paths[i]
            history[done + i] = best_return
        done += k
    wall = time.perf_counter() - t0 - compile_s
    feasible_plan = [e for e in best_path if tree.edge_feasible[e]]
    status = "goal" if reached_goal else ("feasible" if feasible_plan else "no feasible κ")
    return SearchResult(
        best_plan=[tree.edge_kappa[e].copy() for e in feasible_plan], best_return=float(best_return),
        history=history, status=status, num_simulations=budget, num_infeasible=num_infeasible,
        wall_s=wall, compile_s=compile_s, tree=tree,
    )
