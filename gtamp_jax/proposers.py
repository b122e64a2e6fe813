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

from gtamp_jax.evaluate import bucket, quick_jit, timed
from gtamp_jax.optimizers import partition
from gtamp_jax.optimizers.doo import doo_step
from gtamp_jax.optimizers.partition import ASKED, LEAF, PartitionState
from gtamp_jax.problem import Padded
from gtamp_jax.spaces import Box
from gtamp_jax.tree import NO_EDGE, Tree
from gtamp_jax.voo import VOO

__all__ = ["Proposer", "VOOProposer", "UniformProposer", "PartitionProposer", "archive_start", "make"]


class Proposer(Protocol):
    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, float]:
        """Unit-cube κ `[len(nodes), kappa_dim]` for `nodes` (a node may repeat), and compile seconds."""
        ...

    def propose_many(
        self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int
    ) -> tuple[np.ndarray, float]:
        """`n` candidates `[len(nodes), n, kappa_dim]` per node, of which one will become the node's
        new κ (`added`); the first is what `propose` would give."""
        ...

    def added(self, nodes: np.ndarray, edges: np.ndarray) -> None:
        """The κ last proposed for `nodes` became `edges`."""
        ...


def _repeated(proposer, key, tree, nodes, depth, n):
    """`n` independent proposals per node: the proposer asked for every node `n` times."""
    u, spent = proposer.propose(key, tree, np.repeat(nodes, n), np.repeat(depth, n))
    return u.reshape(len(nodes), n, -1), spent


BLOCK_COPY = 8  # the cost of a block's copy of its archive, in lanes' cell tests (`_blocks`)


def _blocks(lane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lanes grouped by archive into blocks of `B` (a power of two): `slots [nb, B]` (each slot's lane,
    −1 where empty) and each block's archive `[nb]`. A block copies its archive once and tests its
    lanes' draws in one matrix product, so `B` is the one that makes padded slots plus copies fewest:
    1 where every lane has an archive of its own, up to 64 where many lanes share one."""
    archives, per = np.unique(lane, return_counts=True)
    best = None
    for width in (1, 2, 4, 8, 16, 32, 64):
        nb = int(np.sum(-(-per // width)))
        cost = bucket(nb) * (width + BLOCK_COPY)
        if best is None or cost < best[0]:
            best = (cost, width)
        if width >= per.max():
            break
    width = best[1]
    order = np.argsort(lane, kind="stable")
    grouped = lane[order]
    rank = np.arange(len(lane)) - np.searchsorted(grouped, grouped)  # position among its archive's lanes
    first_block = np.concatenate([[0], np.cumsum(-(-per // width))])
    block_of = first_block[np.searchsorted(archives, grouped)] + rank // width
    nb = int(block_of.max()) + 1
    slots = np.full((bucket(nb), width), -1, np.int64)
    slots[block_of, rank % width] = order
    rows = np.zeros(bucket(nb), np.int64)
    rows[block_of] = lane[order]
    return slots, rows


@quick_jit(static_argnames=("size", "form", "lam", "first_level"))
def _voo_propose(
    key: jax.Array,
    points: jax.Array,
    values: jax.Array,
    count: jax.Array,
    omega: jax.Array,
    slots: jax.Array,
    rows: jax.Array,
    size: int,
    form: Literal["sampling", "optimistic"],
    lam: float,
    first_level: int,
) -> jax.Array:
    """VOO proposals `[nb, B, kd]` for the lanes in `slots [nb, B]`, block b's from the archive `rows[b]`
    of `points [R, W, kd]` (unit cube), `values [R, W]`, with that archive's ω (`omega [R]`): lane i
    draws from `split(key, size)[i]`, and a block's lanes share the best κ its first lane picks
    (`VOO.ask_shared`)."""
    voo = VOO(
        Box([0.0] * points.shape[2], [1.0] * points.shape[2]),
        form=form,
        lam=lam,
        first_level=first_level,
        capacity=points.shape[1],
        mc_samples=256,
        quadratic=0.0,
        faces=False,
    )

    def block(lanes, p, v, n, w):
        return voo.ask_shared(keys[lanes], voo.init()._replace(points=p, values=v, count=n, omega=w))

    keys = jax.random.split(key, size)
    return jax.vmap(block)(jnp.maximum(slots, 0), points[rows], values[rows], count[rows], omega[rows])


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
    chooses among) before its VOO exploits the best cell; 0 keeps ω constant.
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
    ):
        self.geometry, self.omega, self.form, self.lam = geometry, float(omega), form, float(lam)
        self.first_level, self.restart, self.omega_decay = int(first_level), int(restart), int(omega_decay)
        self.start: dict[int, int] = {}  # node -> index of its first κ the VOO still sees

    def _starts(self, tree: Tree, nodes: np.ndarray) -> np.ndarray:
        """Where each node's archive begins: a node with no feasible κ whose best reward has not risen
        for `restart` κ forgets them, so its VOO starts over from uniform draws."""
        if not self.restart:
            return np.zeros(len(nodes), np.int64)
        return np.array([archive_start(tree, self.start, node, self.restart) for node in nodes.tolist()], np.int64)

    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, float]:
        m, kd = len(nodes), tree.kappa_dim
        size = bucket(m)
        archives, first, lane = np.unique(nodes, return_index=True, return_inverse=True)  # one per node
        r = len(archives)
        table, mask = tree.edges_of(archives)
        begin = self._starts(tree, archives)
        if begin.any():  # a restarted node's archive holds its κ since the restart
            cols = begin[:, None] + np.arange(table.shape[1])[None, :]
            inside = cols < table.shape[1]
            table = np.where(inside, np.take_along_axis(table, np.minimum(cols, table.shape[1] - 1), 1), NO_EDGE)
            mask = table != NO_EDGE
        wide = bucket(int((tree.node_num_edges[archives] - begin).max()), 16, growth=4)
        table, mask = table[:, :wide], mask[:, :wide]
        pad = np.where(mask, table, 0)
        held = bucket(r)  # archives padded apart from the lanes: many lanes may share one
        points = np.full((held, wide, kd), np.nan, np.float32)
        values = np.full((held, wide), -np.inf, np.float32)
        n = table.shape[1]
        unit = self.geometry.to_unit(depth[first][:, None], tree.edge_kappa[pad])
        points[:r, :n] = np.where(mask[..., None], unit, np.nan)
        values[:r, :n] = np.where(mask, tree.edge_q[pad], -np.inf)
        count = np.zeros(held, np.int32)
        count[:r] = tree.node_num_edges[archives] - begin
        omega = np.full(held, self.omega, np.float32)
        if self.omega_decay:
            omega += (1.0 - omega) * np.maximum(0.0, 1.0 - count / self.omega_decay).astype(np.float32)
        slots, rows = _blocks(lane)
        u, spent = timed(
            _voo_propose,
            key,
            points,
            values,
            count,
            omega,
            slots.astype(np.int32),
            rows.astype(np.int32),
            size=size,
            form=self.form,
            lam=self.lam,
            first_level=self.first_level,
        )
        out = np.empty((m, kd), np.float32)
        filled = slots >= 0
        out[slots[filled]] = np.asarray(u)[filled]
        return out, spent

    def propose_many(
        self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int
    ) -> tuple[np.ndarray, float]:
        return _repeated(self, key, tree, nodes, depth, n)

    def added(self, nodes: np.ndarray, edges: np.ndarray) -> None:
        pass


@quick_jit(static_argnames=("shape",))
def _uniform(key: jax.Array, shape: tuple[int, int]) -> jax.Array:
    return jax.random.uniform(key, shape)


class UniformProposer:
    """Uniform κ at every node, blind to the node's archive: the proposer of PW-UCT."""

    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, float]:
        u, spent = timed(_uniform, key, (bucket(len(nodes)), tree.kappa_dim))
        return np.asarray(u)[: len(nodes)], spent

    def propose_many(
        self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int
    ) -> tuple[np.ndarray, float]:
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

    def propose(self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, float]:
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
        (x, new, slot), spent = timed(
            _partition_propose,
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
        return x[inverse, rank], spent

    def propose_many(
        self, key: jax.Array, tree: Tree, nodes: np.ndarray, depth: np.ndarray, n: int
    ) -> tuple[np.ndarray, float]:
        """Randomised DOO: the asked cell's point, then `n − 1` more uniform points in the same cell
        (DOO's cell centre is one point: it takes `n = 1` only)."""
        k_ask, k_more = jax.random.split(key)
        x, spent = self.propose(k_ask, tree, nodes, depth)
        if n == 1:
            return x[:, None], spent
        if not self.randomized:
            raise ValueError("DOO proposes one point per cell (its centre): attempts must be 1 with proposer 'doo'")
        lo, hi = np.zeros((len(nodes), 1, x.shape[1])), np.ones((len(nodes), 1, x.shape[1]))
        for j, (node, slot) in enumerate(self.asked):
            if slot >= 0:
                lo[j, 0], hi[j, 0] = self.trees[node]["lo"][slot], self.trees[node]["hi"][slot]
        more = lo + np.asarray(jax.random.uniform(k_more, (len(nodes), n - 1, x.shape[1]))) * (hi - lo)
        return np.concatenate([x[:, None], more], 1).astype(x.dtype), spent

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


def make(
    name: str,
    geometry: Padded,
    omega: float,
    form: str,
    lam: float,
    first_level: int = 1,
    restart: int = 0,
    omega_decay: int = 0,
) -> Proposer:
    if name == "voo":
        return VOOProposer(geometry, omega, form, lam, first_level, restart, omega_decay)
    if name == "uniform":
        return UniformProposer()
    if name in ("doo", "randdoo"):
        return PartitionProposer(geometry, lam, randomized=name == "randdoo")
    raise ValueError(f"proposer must be 'voo', 'uniform', 'doo' or 'randdoo', got {name!r}")
