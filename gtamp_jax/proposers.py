"""Per-node κ proposers of the tree searches: VOO, uniform (PW-UCT), DOO and randomised DOO.

Every proposer sees a node's own κ and their current Q values, on the unit cube of the node's
operator (`gtamp_jax.problem.Padded`), and proposes one new κ per node for a batch of nodes in one
jitted, vmapped call (or several candidates per node, `propose_many`, for a search that screens
them). Archives are padded to power-of-two widths and batches to power-of-two sizes, so a search
compiles a handful of shapes, not one per node.
"""

from __future__ import annotations

import functools
from typing import Any, Literal, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from gtamp_jax.evaluate import bucket, quick_jit
from gtamp_jax.optimizers import partition
from gtamp_jax.optimizers.doo import doo_step
from gtamp_jax.optimizers.partition import ASKED, LEAF, PartitionState
from gtamp_jax.parts import Proposal
from gtamp_jax.problem import Padded
from gtamp_jax.spaces import Box
from gtamp_jax.tree import Tree
from gtamp_jax.voo import VOO

__all__ = ["Proposer", "VOOProposer", "UniformProposer", "PartitionProposer", "archive_start", "make"]


class Proposer(Protocol):
    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Unit-cube κ `[len(nodes), kappa_dim]` for `nodes` (a node may repeat)."""
        ...

    def propose_many(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int) -> np.ndarray:
        """`n` candidates `[len(nodes), n, kappa_dim]` per node, of which one will become the node's
        new κ (`added`); the first is what `propose` would give."""
        ...

    def added(self, nodes: np.ndarray, edges: np.ndarray) -> None:
        """The κ last proposed for `nodes` became `edges`."""
        ...


def _repeated(proposer, key, tree, nodes, depth, n):
    """`n` independent proposals per node: the proposer asked for every node `n` times."""
    return proposer.propose(key, tree, np.repeat(nodes, n), np.repeat(depth, n)).reshape(len(nodes), n, -1)


@quick_jit(static_argnames=("form", "lam", "first_level"))
def _voo_propose(
    key: jax.Array,
    points: jax.Array,
    values: jax.Array,
    quantile: jax.Array,
    start: jax.Array,
    count: jax.Array,
    omega: jax.Array,
    leader: jax.Array,
    archive: jax.Array,
    lane: jax.Array,
    form: Literal["sampling", "optimistic"],
    lam: float,
    first_level: int,
) -> jax.Array:
    """VOO proposals `[M, kd]` for `M` lanes from archives stored as windows of one pool of unit-cube κ
    (`VOO.ask_windows`): lane i draws with `split(key, M)[lane[i]]` in archive `archive[i]`, whose best κ
    the key of lane `leader[a]` picks. Every shape is fixed by the search (lanes, pool rows, κ width),
    none by what the archives hold, so a search compiles this once."""
    voo = VOO(
        Box([0.0] * points.shape[1], [1.0] * points.shape[1]),
        form=form,
        lam=lam,
        first_level=first_level,
        capacity=points.shape[0],
        mc_samples=256,
        quadratic=0.0,
        faces=False,
    )
    keys = jax.random.split(key, lane.shape[0])
    return voo.ask_windows(keys, points, values, quantile, start, count, omega, leader, archive, lane)


_POOLS: dict[tuple, int] = {}  # the largest pool each kernel shape has compiled for, reused by smaller searches


def _packed(count: np.ndarray, pool: int) -> list[np.ndarray]:
    """Consecutive groups of archives whose counts `[r]` each fit a pool of `pool` rows."""
    groups, at, filled = [], 0, 0
    for i, c in enumerate(count.tolist()):
        if filled + c > pool:
            groups.append(np.arange(at, i))
            at, filled = i, 0
        filled += c
    return [*groups, np.arange(at, len(count))]


def archive_start(tree: Tree, start: dict[int, int], node: int, restart: int) -> int:
    """Index of `node`'s first κ that its draws still see, kept in `start`: a node with no feasible κ
    whose best reward has not risen over its last `restart` κ forgets them (0: never)."""
    begin = start.get(node, 0)
    n = int(tree.node_num_edges[node])
    if restart and tree.node_num_feasible[node] == 0 and n - begin > restart:
        r = tree.edge_reward[tree.node_edges[node, begin:n]]
        if len(r) - 1 - int(np.argmax(r)) >= restart:
            begin = start[node] = n
    return begin


class VOOProposer:
    """VOO at every node; beyond the tree it keeps only where each restarted node's archive begins.

    `omega_decay` > 0: a node's chance of a uniform κ falls linearly from 1 at its first κ to `omega`
    at its `omega_decay`-th, so a node's first κ spread over its space (the alternatives a root switch
    chooses among) before its VOO exploits the best cell; 0 keeps ω constant. `lanes`: proposals per
    call (the search's batch times its screening attempts), `pool`: rows for the archives of one call
    (a node holds at most one κ per simulation, so the search sizes it from its budget); both fix the
    kernel's shapes, so that a search compiles it once and another search with the same batch, a
    budget up to this one's and any seed compiles nothing. A call that needs more grows them to the
    next bucket.
    """

    def __init__(
        self,
        geometry: Padded,
        omega: float,
        form: str = "sampling",
        lam: float = 0.5,
        first_level: int = 1,
        restart: int = 0,
        omega_decay: int = 0,
        lanes: int = 1,
        pool: int = 16,
    ):
        self.geometry, self.omega, self.form, self.lam = geometry, float(omega), form, float(lam)
        self.first_level, self.restart, self.omega_decay = int(first_level), int(restart), int(omega_decay)
        self.start: dict[int, int] = {}  # node -> index of its first κ the VOO still sees
        self.lanes = bucket(lanes)
        self.shape = (self.lanes, geometry.lo.shape[1], form, float(lam), int(first_level))
        self.pool = max(bucket(pool, 16), _POOLS.get(self.shape, 0))
        _POOLS[self.shape] = self.pool

    def _starts(self, tree: Tree, nodes: np.ndarray) -> np.ndarray:
        """Where each node's archive begins: a node with no feasible κ whose best reward has not risen
        for `restart` κ forgets them, so its VOO starts over from uniform draws."""
        if not self.restart:
            return np.zeros(len(nodes), np.int64)
        return np.array([archive_start(tree, self.start, node, self.restart) for node in nodes.tolist()], np.int64)

    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> np.ndarray:
        m = len(nodes)
        archives, first, lane_archive = np.unique(nodes, return_index=True, return_inverse=True)  # one per node
        begin = self._starts(tree, archives)
        count = (tree.node_num_edges[archives] - begin).astype(np.int64)
        if m > self.lanes or count.max() > self.pool:  # past what the search sized: the next bucket
            self.lanes, self.pool = bucket(max(m, self.lanes)), bucket(max(int(count.max()), self.pool), 16)
        out = np.empty((m, tree.kappa_dim), np.float32)
        for mine in _packed(count, self.pool):  # archives whose κ fill one pool together: usually all of them
            lanes = np.flatnonzero(np.isin(lane_archive, mine))
            pool = self._pool(tree, archives[mine], begin[mine], count[mine], depth[first[mine]], first[mine])
            which, ids = np.zeros(self.lanes, np.int32), np.zeros(self.lanes, np.int32)
            which[: len(lanes)], ids[: len(lanes)] = np.searchsorted(mine, lane_archive[lanes]), lanes
            u = _voo_propose(
                key,
                *pool,
                which,
                ids,
                form=self.form,
                lam=self.lam,
                first_level=self.first_level,
            )
            out[lanes] = np.asarray(u)[: len(lanes)]
        return out

    def _pool(self, tree: Tree, archives, begin, count, depth, leaders) -> tuple[np.ndarray, ...]:
        """The pool of `archives` (their κ from `begin`, `count` of them, at `depth`; the first lane of
        each, `leaders`, picks its best κ) as `_voo_propose` reads it: points, values, quantiles and the
        archives' starts, counts, ω and leaders."""
        r, kd, size = len(archives), tree.kappa_dim, self.lanes
        table, _ = tree.edges_of(archives)
        cols = np.minimum(begin[:, None] + np.arange(table.shape[1])[None, :], table.shape[1] - 1)
        held = np.arange(table.shape[1])[None, :] < count[:, None]
        edges = np.take_along_axis(table, cols, 1)[held]  # every archive's κ, archive after archive
        start = np.zeros(size, np.int32)
        start[:r] = np.concatenate([[0], np.cumsum(count)[:-1]])
        points = np.zeros((self.pool, kd), np.float32)
        values = np.full(self.pool, -np.inf, np.float32)
        quantile = np.zeros(self.pool, np.float32)
        points[: len(edges)] = self.geometry.to_unit(np.repeat(depth, count), tree.edge_kappa[edges])
        values[: len(edges)] = tree.edge_q[edges]
        if self.form == "optimistic":  # each κ's value quantile within its own archive
            for a in range(r):
                rows = slice(start[a], start[a] + count[a])
                rank = np.argsort(np.argsort(values[rows], kind="stable"), kind="stable")
                quantile[rows] = rank / max(int(count[a]) - 1, 1)
        counts = np.zeros(size, np.int32)
        counts[:r] = count
        omega = np.full(size, self.omega, np.float32)
        if self.omega_decay:
            omega += (1.0 - omega) * np.maximum(0.0, 1.0 - counts / self.omega_decay).astype(np.float32)
        leader = np.zeros(size, np.int32)
        leader[:r] = leaders
        return points, values, quantile, start, counts, omega, leader

    def propose_many(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int) -> np.ndarray:
        return _repeated(self, key, tree, nodes, depth, n)

    def added(self, nodes: np.ndarray, edges: np.ndarray) -> None:
        pass


@quick_jit(static_argnames=("shape",))
def _uniform(key: jax.Array, shape: tuple[int, int]) -> jax.Array:
    return jax.random.uniform(key, shape)


class UniformProposer:
    """Uniform κ at every node, blind to the node's archive: the proposer of PW-UCT. Draws for `lanes`
    (the search's batch times its attempts) at least, one shape per search."""

    def __init__(self, lanes: int = 1):
        self.lanes = bucket(lanes)

    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> np.ndarray:
        return np.asarray(_uniform(key, (max(bucket(len(nodes)), self.lanes), tree.kappa_dim)))[: len(nodes)]

    def propose_many(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int) -> np.ndarray:
        return _repeated(self, key, tree, nodes, depth, n)

    def added(self, nodes: np.ndarray, edges: np.ndarray) -> None:
        pass


@functools.cache
def _empty(cells: int, kd: int) -> dict[str, np.ndarray]:
    state = partition.new_tree(Box([0.0] * kd, [1.0] * kd), cells)
    return {k: np.array(v) for k, v in state._asdict().items()} | {"edge": np.full(cells, -1, np.int64)}


def _fresh(cells: int, kd: int) -> dict[str, np.ndarray]:
    """An empty partition tree on the host (a copy of one built once per shape)."""
    return {k: v.copy() for k, v in _empty(cells, kd).items()}


@quick_jit(static_argnames=("n", "lam", "randomized"))
def _partition_propose(keys, state: PartitionState, count, weights, n: int, lam: float, randomized: bool):
    """`count ≤ n` κ per node from its own partition tree: the centres (DOO) or uniform points
    (randomised DOO) of its next cells; returns κ `[K, n, kd]`, the trees, and the asked cells `[K, n]`
    (−1 where untracked)."""
    unit = Box([0.0] * weights.shape[1], [1.0] * weights.shape[1])

    def one(key, s, c, w):
        k_full, k_cell = jax.random.split(key)
        diameter = jnp.sqrt(jnp.sum(w))
        x, s = partition.grow(unit, k_full, s, n, lambda t: doo_step(t, w, lam, diameter), n + 1, weights=w, count=c)
        cells = s.value.shape[0]
        slots = jnp.sort(jnp.where(s.status == ASKED, jnp.arange(cells), cells))[:n]
        tracked = slots < cells
        safe = jnp.minimum(slots, cells - 1)
        inside = s.lo[safe] + jax.random.uniform(k_cell, x.shape) * (s.hi[safe] - s.lo[safe])
        x = jnp.where(randomized & tracked[:, None], inside, x)
        return x, s, jnp.where(tracked, slots, -1)

    return jax.vmap(one)(keys, state, count, weights)


class PartitionProposer:
    """DOO (cell centres) or randomised DOO (uniform in the cell) with a binary partition tree per node.

    A node's tree lives on the host between asks and grows in capacities 4, 16, 64, …; its leaf
    values are refreshed from the current Q of the κ evaluated in each cell before every ask. A node
    asked several times in one batch asks for that many cells at once, as batched DOO does.
    """

    def __init__(self, geometry: Padded, lam: float, randomized: bool):
        self.geometry, self.lam, self.randomized = geometry, float(lam), bool(randomized)
        self.trees: dict[int, dict[str, np.ndarray]] = {}
        self.asked: list[tuple[int, int]] = []

    def _tree(self, node: int, kd: int, asks: int) -> dict[str, np.ndarray]:
        t = self.trees.get(node)
        if t is None:
            t = self.trees[node] = _fresh(4, kd)
        need = int(t["size"]) + 2 * asks + 2
        if need > t["value"].shape[0]:
            grown = _fresh(bucket(need, growth=4), kd)
            n = t["value"].shape[0]
            for k, v in t.items():
                if v.ndim:
                    grown[k][:n] = v
                else:
                    grown[k] = v
            t = self.trees[node] = grown
        return t

    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> np.ndarray:
        kd = tree.kappa_dim
        unique, first, inverse, counts = np.unique(nodes, return_index=True, return_inverse=True, return_counts=True)
        trees = [self._tree(int(node), kd, int(c)) for node, c in zip(unique, counts, strict=True)]
        cells = max(t["value"].shape[0] for t in trees)
        size = bucket(len(nodes))  # lanes and asks per lane padded to the batch: one compile per capacity
        trees += [trees[0]] * (size - len(unique))
        batch: dict[str, Any] = {k: np.stack([_padded(t[k], cells, k) for t in trees]) for k in trees[0]}
        leaf = batch["status"] == LEAF
        batch["value"] = np.where(leaf, tree.edge_q[np.maximum(batch["edge"], 0)], -np.inf).astype(np.float32)
        state = PartitionState(**{k: batch[k] for k in PartitionState._fields})
        count = np.concatenate([counts, np.zeros(size - len(unique), np.int64)]).astype(np.int32)
        weights = self.geometry.weights[np.concatenate([depth[first], np.full(size - len(unique), depth[first[0]])])]
        x, new, slot = _partition_propose(
            jax.random.split(key, size),
            state,
            count,
            weights,
            n=bucket(len(nodes)),
            lam=self.lam,
            randomized=self.randomized,
        )
        x, slot = np.asarray(x), np.asarray(slot)
        new = {k: np.asarray(getattr(new, k)) for k in PartitionState._fields}  # one transfer, then host slices
        for i, node in enumerate(unique.tolist()):
            t = self.trees[node]
            n = t["value"].shape[0]
            for k, v in new.items():
                t[k] = v[i, :n].copy() if v.ndim > 1 else v[i].copy()
        rank = np.zeros(len(nodes), np.int64)
        seen: dict[int, int] = {}
        for j, node in enumerate(nodes.tolist()):
            rank[j] = seen.get(node, 0)
            seen[node] = rank[j] + 1
        self.asked = [(int(nodes[j]), int(slot[inverse[j], rank[j]])) for j in range(len(nodes))]
        return x[inverse, rank]

    def propose_many(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int) -> np.ndarray:
        """Randomised DOO: the asked cell's point, then `n − 1` more uniform points in the same cell
        (DOO's cell centre is one point: it takes `n = 1` only)."""
        k_ask, k_more = jax.random.split(key)
        x = self.propose(k_ask, tree, nodes, depth)
        if n == 1:
            return x[:, None]
        if not self.randomized:
            raise ValueError("DOO proposes one point per cell (its centre): attempts must be 1 with proposer 'doo'")
        lo, hi = np.zeros((len(nodes), 1, x.shape[1])), np.ones((len(nodes), 1, x.shape[1]))
        for j, (node, slot) in enumerate(self.asked):
            if slot >= 0:
                lo[j, 0], hi[j, 0] = self.trees[node]["lo"][slot], self.trees[node]["hi"][slot]
        more = lo + np.asarray(jax.random.uniform(k_more, (len(nodes), n - 1, x.shape[1]))) * (hi - lo)
        return np.concatenate([x[:, None], more], 1).astype(x.dtype)

    def added(self, nodes: np.ndarray, edges: np.ndarray) -> None:
        for (node, slot), edge in zip(self.asked, np.asarray(edges).tolist(), strict=True):
            if slot >= 0:
                t = self.trees[node]
                t["edge"][slot], t["status"][slot] = edge, LEAF
                t["num_evals"] = t["num_evals"] + 1
        self.asked = []


def _padded(a: np.ndarray, cells: int, name: str) -> np.ndarray:
    if a.ndim == 0 or a.shape[0] == cells:
        return a
    fill = {"value": -np.inf, "edge": -1}.get(name, 0)
    out = np.full((cells, *a.shape[1:]), fill, a.dtype)
    out[: a.shape[0]] = a
    return out


def make(proposal: Proposal, geometry: Padded, lanes: int = 1, pool: int = 16) -> Proposer:
    """The proposer of `proposal` (`gtamp_jax.parts`); `lanes` and `pool` size a VOO's kernel (`VOOProposer`)."""
    p = proposal
    if p.kind == "voo":
        return VOOProposer(geometry, p.omega, p.form, p.lam, p.first_level, p.restart, p.omega_decay, lanes, pool)
    if p.kind == "uniform":
        return UniformProposer(lanes)
    if p.kind in ("doo", "randdoo"):
        return PartitionProposer(geometry, p.lam, randomized=p.kind == "randdoo")
    raise ValueError(f"proposer must be 'voo', 'uniform', 'doo' or 'randdoo', got {p.kind!r}")
