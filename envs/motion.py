"""Motion feasibility of the robot base: a lazy roadmap (seed §3.2, §8).

The roadmap is a grid of base poses (x, y on a `step` lattice × `n_yaw` headings) built once per scene
against static geometry: nodes where the bare base touches no wall and edges (8 neighbours at a heading,
turns in place) whose interpolated poses are all clear. A query re-checks the edges of its current
shortest path against the movable objects and what the robot carries, all queries' edges in one batch
per round, drops the blocked ones and searches again (lazy PRM) until a path holds or none is left.
A search still open after `LAZY_ROUNDS` rounds (and, for small pockets, after `FLOOD_ROUNDS`) first
grows the start's and the goal's components over clear edges, the smaller first, checking the edges
they reach: a goal in a pocket (or a start boxed in) is infeasible once its component closes, at the
cost of the pocket's edges. Goals whose components meet check every edge not checked yet in one
batch and search once more, exactly: so the verdict and cost are the shortest valid path's whatever
the rounds or the batch (a cap that answered "infeasible" made a verdict depend on the batch), and a
goal walled off by many blocked edges costs at most one sweep of the roadmap, not a round per edge.
Configurations and whole segments apart from everything in the plane (`envs.broadphase`, exact) are
clear without the engine; the engine checks the rest. Shortest paths come from
`scipy.sparse.csgraph.dijkstra`. When the start and goal lie in two regions that the spec connects,
the path passes through one of their connecting regions. Cost = metres driven + `turn` metres per radian turned.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from envs.broadphase import reach, separated, swept_apart
from envs.checks import Configs
from envs.scene import Scene

__all__ = ["Motion", "Roadmap", "estimate"]

TURN = 0.2  # metres of cost per radian turned
CHUNK = 1024  # configurations per checker call: bounds the batch shapes an engine compiles
LAZY_ROUNDS = 20  # lazy rounds before a search checks all its remaining edges at once
FLOOD_ROUNDS = 4  # lazy rounds before a search first looks for goals walled off in small pockets
POCKET = 300  # roadmap nodes that first look grows a component to (the one before the sweep: no bound)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def estimate(start: np.ndarray, goal: np.ndarray, turn: float = TURN) -> np.ndarray:
    """Straight-line cost `[B]` from `start [B, 3]` to `goal [B, 3]`, no checks: the roll-out estimate."""
    return np.linalg.norm(goal[..., :2] - start[..., :2], axis=-1) + turn * np.abs(_wrap(goal[..., 2] - start[..., 2]))


def _segment(a: np.ndarray, b: np.ndarray, points: int) -> np.ndarray:
    """`points` poses from `a [..., 3]` to `b [..., 3]` (both included), the heading the short way round."""
    t = np.linspace(0.0, 1.0, points)[:, None]
    d = np.concatenate([b[..., :2] - a[..., :2], _wrap(b[..., 2:] - a[..., 2:])], -1)
    return a[..., None, :] + t * d[..., None, :]


def _segments(a: np.ndarray, b: np.ndarray, resolution: float) -> np.ndarray:
    """Poses `[K, M, 3]` from `a [K, 3]` to `b [K, 3]`, each segment at most `resolution` apart (metres,
    radians counted as metres) at its own count, padded with its end pose: a segment's poses, and so
    its verdict, do not depend on the other segments of its batch."""
    count = np.maximum(2, np.ceil(estimate(a, b, 1.0) / resolution).astype(np.int64) + 1)
    m = int(count.max(initial=2))
    t = np.minimum(np.arange(m)[None] / (count[:, None] - 1), 1.0)[..., None]  # [K, M, 1]
    d = np.concatenate([b[..., :2] - a[..., :2], _wrap(b[..., 2:] - a[..., 2:])], -1)
    return a[:, None] + t * d[:, None]


@dataclasses.dataclass
class Motion:
    """Answers of a batch of queries."""

    feasible: np.ndarray  # [B] bool
    length: np.ndarray  # [B] cost of the path (inf where infeasible)
    paths: list[np.ndarray]  # B arrays of poses [m, 3] (empty where infeasible)
    checks: int  # configurations checked


class Roadmap:
    """The grid roadmap of `scene`, checked with `check` (a `envs.checks` checker); `broadphase`: settle
    configurations apart in the plane without it. `remember`: how many obstacle layouts (objects, what
    is carried, the gripper) keep their edge verdicts between queries, least recently used first out
    (0: none) — a tree's κ at one node all plan among the same objects, and an edge's verdict depends
    on nothing else. `pockets`: settle goals walled off from the start by growing the two components
    before sweeping the roadmap (False: sweep at once; the same answers). `num_checks` counts
    configurations checked, `num_engine_checks` those the engine saw. `halo`: from a query's second lazy round
    on, the edges within that many hops of its path are checked with it (0: the path's only) — a path blocked
    once tends to be blocked again one cell over. `per_object`: how many (carried configuration, object, object
    pose) triples keep the verdicts of the edges checked against that object alone (0: none) — a configuration
    collides in a layout exactly when it collides with one of its objects or a wall (present in every layout),
    so an edge is checked against a placed object once and that verdict serves every later layout holding the
    object at that pose, as every state below a placement in a tree does; a query starts from every verdict its
    layout's objects and walls already settle."""

    def __init__(
        self,
        scene: Scene,
        check: Callable[[Configs], np.ndarray],
        step: float = 0.2,
        n_yaw: int = 8,
        resolution: float = 0.05,
        connect: int = 6,
        turn: float = TURN,
        broadphase: bool = True,
        remember: int = 64,
        pockets: bool = True,
        halo: int = 0,
        per_object: int = 0,
    ):
        if remember < 0 or halo < 0 or per_object < 0:
            raise ValueError(
                f"roadmap: remember, halo and per_object must be >= 0, got {remember}, {halo} and {per_object}"
            )
        self.scene, self.check, self.turn, self.connect = scene, check, turn, connect
        self.broadphase, self.pockets = broadphase, pockets
        self.remember, self.halo = int(remember), int(halo)
        self.verdicts: collections.OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = collections.OrderedDict()
        self.per_object = int(per_object)
        self.objects: collections.OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = collections.OrderedDict()
        self.resolution = resolution
        spec = scene.spec
        (x0, y0), (x1, y1) = spec.workspace.lo, spec.workspace.hi
        xs = np.arange(x0 + step / 2, x1, step)
        ys = np.arange(y0 + step / 2, y1, step)
        yaws = _wrap(np.arange(n_yaw) * 2 * np.pi / n_yaw)
        gx, gy, gk = np.meshgrid(np.arange(len(xs)), np.arange(len(ys)), np.arange(n_yaw), indexing="ij")
        grid = np.stack([gx.ravel(), gy.ravel(), gk.ravel()], -1)
        poses = np.stack([xs[grid[:, 0]], ys[grid[:, 1]], yaws[grid[:, 2]]], -1)
        self.num_checks = self.num_engine_checks = 0
        ok = self._clear(poses[:, None])
        index = -np.ones((len(xs), len(ys), n_yaw), np.int64)
        keep = np.flatnonzero(ok)
        index[tuple(grid[keep].T)] = np.arange(len(keep))
        self.nodes, grid = poses[keep], grid[keep]
        moves = [(1, 0, 0), (0, 1, 0), (1, 1, 0), (1, -1, 0), (0, 0, 1)]
        src, dst = [], []
        for dx, dy, dk in moves:
            j = grid + np.array([dx, dy, dk])
            j[:, 2] %= n_yaw
            inside = (j[:, 0] < len(xs)) & (j[:, 1] >= 0) & (j[:, 1] < len(ys))
            target = np.full(len(grid), -1)
            target[inside] = index[tuple(j[inside].T)]
            has = target >= 0
            src.append(np.flatnonzero(has))
            dst.append(target[has])
        src, dst = np.concatenate(src), np.concatenate(dst)
        self.points = max(2, math.ceil(step * math.sqrt(2) / resolution) + 1)
        clear = self._clear(_segment(self.nodes[src], self.nodes[dst], self.points))
        self.src, self.dst = src[clear], dst[clear]
        self.cost = estimate(self.nodes[self.src], self.nodes[self.dst], turn)
        self.edge_poses = _segment(self.nodes[self.src], self.nodes[self.dst], self.points)  # [E, M, 3]
        self.edge_mid = (self.nodes[self.src, :2] + self.nodes[self.dst, :2]) / 2  # [E, 2]
        self.edge_half = np.linalg.norm(self.nodes[self.dst, :2] - self.nodes[self.src, :2], axis=-1) / 2  # [E]
        ids = np.arange(1, len(self.src) + 1)  # stored + 1: a sparse matrix's absent entries read 0
        n = len(self.nodes)
        self.edge_ids = csr_matrix(
            (np.concatenate([ids, ids]), (np.concatenate([self.src, self.dst]), np.concatenate([self.dst, self.src]))),
            shape=(n, n),
        )
        self.static_checks = self.num_checks

    @property
    def num_nodes(self) -> int:
        return len(self.nodes)

    @property
    def num_edges(self) -> int:
        return len(self.src)

    def _clear(self, poses: np.ndarray, template: Configs | None = None, rows: np.ndarray | None = None) -> np.ndarray:
        """Whether every pose of `poses [K, M, 3]` is collision-free: the bare base with every object parked
        (static), or with `template` row `rows[k]`'s objects, gripper and carried object. A segment whose
        swept disk is apart from everything is clear at once; the others go coarse to fine (the middle
        pose, the quarter points, the rest) and stop at their first collision: the verdict is every
        pose's, the work less."""
        k, m = poses.shape[:2]
        clear = np.ones(k, bool)
        todo = np.ones(k, bool)
        if self.broadphase:
            c = self._configs(poses[:, 0], template, rows)
            centre = (poses[:, 0, :2] + poses[:, -1, :2]) / 2
            radius = np.linalg.norm(poses[..., :2] - centre[:, None], axis=-1).max(-1) + reach(self.scene, c)
            todo = ~swept_apart(self.scene, centre, radius, c)
        for stage in _stages(m):
            alive = np.flatnonzero(clear & todo)
            if not len(alive):
                break
            ok = self._poses(
                self._configs(
                    poses[alive][:, stage].reshape(-1, 3),
                    template,
                    None if rows is None else np.repeat(rows[alive], len(stage)),
                )
            )
            clear[alive] = ok.reshape(len(alive), len(stage)).all(-1)
        return clear

    def _configs(self, flat: np.ndarray, template: Configs | None, r: np.ndarray | None) -> Configs:
        """Configurations of base poses `flat [P, 3]`: the bare base among parked objects, or template row `r[p]`."""
        if template is None:
            n = self.scene.num_objects
            robot = np.concatenate([flat, np.zeros((len(flat), 3))], -1)
            c = Configs(
                robot,
                np.zeros((len(flat), n, 3)),
                np.full(len(flat), -1),
                np.zeros((len(flat), 3)),
                np.full(len(flat), -1),
            )
            return _park_all(c, self.scene)
        return Configs(
            np.concatenate([flat, template.robot[r, 3:]], -1),
            template.objects[r],
            template.held[r],
            template.carry[r],
            template.touch[r],
        )

    def _poses(self, c: Configs) -> np.ndarray:
        """Verdicts of configurations `c`: the planar separation test, then the engine on the rest."""
        self.num_checks += len(c.robot)
        ok = separated(self.scene, c) if self.broadphase else np.zeros(len(c.robot), bool)
        rest = np.flatnonzero(~ok)
        self.num_engine_checks += len(rest)
        for a in range(0, len(rest), CHUNK):
            part = rest[a : a + CHUNK]
            ok[part] = self.check(Configs(*(f[part] for f in c)))
        return ok

    def _via(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """Roadmap nodes of the connecting regions between the regions of `start` and `goal`, if any: with
        more than one (two doorways between the same rooms), the search takes the shortest valid path
        through any of them."""
        spec = self.scene.spec

        def where(p):
            return {n for n, r in spec.regions.items() if r.contains(p[None, None, :2])[0]}

        a, b = where(start), where(goal)
        nodes = [
            np.flatnonzero(c.region.contains(self.nodes[:, None, :2]))
            for c in spec.connecting
            if (c.between[0] in a and c.between[1] in b and c.between[0] not in b)
            or (c.between[1] in a and c.between[0] in b and c.between[1] not in b)
        ]
        return np.unique(np.concatenate(nodes)) if nodes else None

    def plan(self, start: np.ndarray, goal: np.ndarray, template: Configs) -> Motion:
        """Paths from `start [B, 3]` to `goal [B, 3]` among `template`'s objects, carrying what it carries
        (its robot columns 3: give the gripper's pose). Queries that share the start and everything but
        the goal share one search: one Dijkstra tree per round and one verdict per edge."""
        b = len(start)
        before = self.num_checks
        feasible, length, paths = np.zeros(b, bool), np.full(b, np.inf), [np.zeros((0, 3)) for _ in range(b)]
        direct = self._clear(_segments(start, goal, self.resolution), template, np.arange(b))
        vias = [self._via(start[q], goal[q]) for q in range(b)]
        for q in range(b):
            if direct[q] and vias[q] is None:
                feasible[q], length[q] = True, float(estimate(start[q], goal[q], self.turn))
                paths[q] = np.stack([start[q], goal[q]])
        rest = [q for q in range(b) if not feasible[q]]
        groups: dict[bytes, list[int]] = {}
        for q in rest:
            key = b"".join(
                np.ascontiguousarray(a[q]).tobytes()
                for a in (template.robot[:, 3:], template.objects, template.held, template.carry, start)
            )
            groups.setdefault(key, []).append(q)
        for group in groups.values():
            self._group(np.array(group), start, goal, template, vias, feasible, length, paths)
        return Motion(feasible, length, paths, self.num_checks - before)

    def _group(self, group, start, goal, template, vias, feasible, length, paths) -> None:
        """Lazy search for queries `group` that share a start and obstacles; fills the answers in place."""
        n, g, q0 = self.num_nodes, len(group), group[0]
        ends = np.concatenate([start[q0][None], goal[group]])
        near = np.argsort(estimate(ends[:, None], self.nodes[None], self.turn), axis=1)[:, : self.connect]  # [1 + g, c]
        seg_a, seg_b = np.repeat(ends, self.connect, axis=0), self.nodes[near.ravel()]
        joined = self._clear(_segments(seg_a, seg_b, self.resolution), template, np.full(len(seg_a), q0)).reshape(
            1 + g, self.connect
        )
        cost = estimate(seg_a, seg_b, self.turn).reshape(1 + g, self.connect)
        if not joined[0].any():
            return
        blocked, verified = self._verdicts(template, q0)
        if self.per_object:
            self._prefill(template, q0, blocked, verified)
        todo = [i for i in range(g) if joined[1 + i].any()]
        rounds = 0
        while todo:  # every round blocks a new edge of each unresolved path
            rounds += 1
            if self.pockets and rounds in (FLOOD_ROUNDS + 1, LAZY_ROUNDS + 1):  # drop goals walled off from the start
                cap = POCKET if rounds == FLOOD_ROUNDS + 1 else n
                start_nodes = near[0][joined[0]]
                todo = [
                    i
                    for i in todo
                    if vias[group[i]] is not None
                    or not self._walled_off(
                        start_nodes, near[1 + i][joined[1 + i]], template, q0, blocked, verified, cap
                    )
                ]
                if not todo:
                    break
            if rounds == LAZY_ROUNDS + 1:  # check the rest at once: the next search is exact
                need = np.flatnonzero(~verified)
                blocked[need] = self._blocked(need, template, q0)
                verified[:] = True
            open_ = ~blocked
            s_n, s_c = near[0][joined[0]], cost[0][joined[0]]
            g_src, g_dst, g_w = [], [], []
            for i in todo:
                g_src.append(near[1 + i][joined[1 + i]])
                g_dst.append(np.full(joined[1 + i].sum(), n + 1 + i))
                g_w.append(cost[1 + i][joined[1 + i]])
            src = np.concatenate([self.src[open_], self.dst[open_], np.full(len(s_n), n)] + g_src)
            dst = np.concatenate([self.dst[open_], self.src[open_], s_n] + g_dst)
            w = np.concatenate([self.cost[open_], self.cost[open_], s_c] + g_w) + 1e-9
            graph = csr_matrix((w, (src, dst)), shape=(n + 1 + g, n + 1 + g))
            d_s, p_s = dijkstra(graph, indices=n, return_predecessors=True)
            with_via = [i for i in todo if vias[group[i]] is not None]
            if with_via:
                d_g, p_g = dijkstra(graph.T.tocsr(), indices=[n + 1 + i for i in with_via], return_predecessors=True)
            routes = {}
            for i in todo:
                via = vias[group[i]]
                if via is None:
                    if np.isfinite(d_s[n + 1 + i]):
                        routes[i] = (_chain(p_s, n + 1 + i), d_s[n + 1 + i])
                elif len(via):
                    j = with_via.index(i)
                    total = d_s[via] + d_g[j][via]
                    k = int(np.argmin(total))
                    if np.isfinite(total[k]):
                        routes[i] = (_chain(p_s, via[k]) + _chain(p_g[j], via[k])[::-1][1:], total[k])
            todo = [i for i in todo if i in routes]
            routes = {i: (np.array([c for c in chain if c < n], np.int64), c) for i, (chain, c) in routes.items()}
            edges = {i: self._edges(nodes) for i, (nodes, _) in routes.items()}
            need = np.unique(np.concatenate([e for e in edges.values()] + [np.zeros(0, np.int64)]))
            if self.halo and rounds > 1:  # a path blocked before: check the edges around it as well
                near_path = np.unique(np.concatenate([nodes for nodes, _ in routes.values()] + [np.zeros(0, np.int64)]))
                for _ in range(self.halo):
                    around = self.edge_ids[near_path].tocoo()
                    need = np.union1d(need, around.data.astype(np.int64) - 1)
                    near_path = np.union1d(near_path, around.col)
            need = need[~verified[need]]
            if len(need):
                blocked[need] = self._blocked(need, template, q0)
                verified[need] = True
            still = []
            for i in todo:
                if blocked[edges[i]].any():
                    still.append(i)
                    continue
                q = group[i]
                feasible[q], length[q] = True, routes[i][1]
                paths[q] = np.concatenate([start[q][None], self.nodes[routes[i][0]], goal[q][None]])
            todo = still

    def _walled_off(
        self,
        a: np.ndarray,
        b: np.ndarray,
        template: Configs,
        q: int,
        blocked: np.ndarray,
        verified: np.ndarray,
        cap: int,
    ) -> bool:
        """Whether no clear path joins roadmap nodes `a` to nodes `b` among template row `q`'s obstacles:
        grows both sets' components over clear edges, the smaller one a layer at a time, checking the
        edges it reaches (`blocked` and `verified` updated in place). True once a component is closed
        without meeting the other: a goal in a pocket, or a start boxed in, costs the pocket's edges,
        not a sweep of the roadmap. False as soon as they meet, or once the smaller holds over `cap` nodes."""
        n = self.num_nodes
        reached = [np.zeros(n, bool), np.zeros(n, bool)]
        frontier = [np.unique(a), np.unique(b)]
        for side in (0, 1):
            reached[side][frontier[side]] = True
        while True:
            if (reached[0] & reached[1]).any():
                return False
            if not len(frontier[0]) or not len(frontier[1]):
                return True
            side = int(reached[1].sum() < reached[0].sum())
            if reached[side].sum() > cap:
                return False
            rows = self.edge_ids[frontier[side]].tocoo()
            edge, other = rows.data.astype(np.int64) - 1, rows.col
            need = np.unique(edge[~verified[edge]])
            if len(need):
                blocked[need] = self._blocked(need, template, q)
                verified[need] = True
            fresh = np.unique(other[~blocked[edge]])
            fresh = fresh[~reached[side][fresh]]
            reached[side][fresh] = True
            frontier[side] = fresh

    def _verdicts(self, template: Configs, q: int) -> tuple[np.ndarray, np.ndarray]:
        """The edges known blocked and those checked `[E]` among template row `q`'s obstacles, shared with
        every later query among the same ones (updated in place)."""
        if not self.remember:
            return np.zeros(self.num_edges, bool), np.zeros(self.num_edges, bool)
        key = b"".join(
            np.ascontiguousarray(a[q]).tobytes()
            for a in (template.robot[:, 3:], template.objects, template.held, template.carry, template.touch)
        )
        known = self.verdicts.pop(key, None)
        if known is None:
            known = (np.zeros(self.num_edges, bool), np.zeros(self.num_edges, bool))
        self.verdicts[key] = known
        while len(self.verdicts) > self.remember:
            self.verdicts.popitem(last=False)
        return known

    def _entries(self, template: Configs, q: int) -> tuple[Configs, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
        """Template row `q` and its obstacles' kept verdicts: per entry — the walls (unless the bare base's
        static roadmap settles them) and each object on the floor — its verdicts `[E]` int8 (0 unknown, 1
        clear, 2 blocked; updated in place), the edges near it `[E]` bool and the object layout to check it
        alone in."""
        row = Configs(*(a[q : q + 1] for a in template))
        (x0, y0), (x1, y1) = self.scene.spec.workspace.lo, self.scene.spec.workspace.hi
        carry = b"".join(np.ascontiguousarray(a).tobytes() for a in (row.robot[:, 3:], row.held, row.carry))
        far = _park_all(row, self.scene).objects[0]
        radius = None
        entries = []
        if not (row.held[0] < 0 and not row.robot[0, 3:].any()):
            entries.append((carry + b"walls", -1, None))
        for o in range(self.scene.num_objects):
            pose = row.objects[0, o]
            if o != row.held[0] and x0 - 1 <= pose[0] <= x1 + 1 and y0 - 1 <= pose[1] <= y1 + 1:  # on the floor
                entries.append((carry + o.to_bytes(4, "little", signed=True) + pose.tobytes(), o, pose))
        out = []
        for key, o, pose in entries:
            kept = self.objects.pop(key, None)
            if kept is None:
                if o < 0:
                    near = np.ones(self.num_edges, bool)
                else:
                    if radius is None:
                        half = np.array([b.size[:2] for b in self.scene.spec.objects], np.float64).reshape(-1, 2) / 2
                        radius = reach(self.scene, row)[0] + np.linalg.norm(half, axis=-1)  # [N]
                    near = np.linalg.norm(self.edge_mid - pose[:2], axis=-1) <= self.edge_half + radius[o]
                kept = (np.zeros(self.num_edges, np.int8), near)
            self.objects[key] = kept
            alone = far.copy()
            if o >= 0:
                alone[o] = pose
            out.append((*kept, alone))
        while len(self.objects) > self.per_object:
            self.objects.popitem(last=False)
        return row, out

    def _prefill(self, template: Configs, q: int, blocked: np.ndarray, verified: np.ndarray) -> None:
        """What the kept per-object verdicts already settle for template row `q`'s layout, in place: an
        edge is blocked when one of its obstacles is known to block it, clear when all are known not to."""
        _, entries = self._entries(template, q)
        unknown = np.zeros(self.num_edges, bool)
        for verdicts, near, _ in entries:
            blocked |= near & (verdicts == 2)
            unknown |= near & (verdicts == 0)
        verified |= blocked | ~unknown

    def _blocked(self, edges: np.ndarray, template: Configs, q: int) -> np.ndarray:
        """`[len(edges)]` bool: the edges blocked among template row `q`'s obstacles — with `per_object`,
        from the verdicts kept per obstacle: each edge is checked only against the walls and the objects
        near it whose verdict is not known yet, each alone, all in one batch."""
        if not self.per_object:
            return ~self._clear(self.edge_poses[edges], template, np.full(len(edges), q))
        row, entries = self._entries(template, q)
        todo = [np.flatnonzero(near[edges] & (verdicts[edges] == 0)) for verdicts, near, _ in entries]
        count = [len(t) for t in todo]
        if sum(count):
            single = Configs(
                np.repeat(row.robot, len(entries), 0),
                np.stack([e[2] for e in entries]),
                np.repeat(row.held, len(entries)),
                np.repeat(row.carry, len(entries), 0),
                np.full(len(entries), -1),
            )
            clear = self._clear(
                self.edge_poses[edges[np.concatenate(todo)]], single, np.repeat(np.arange(len(entries)), count)
            )
            for (verdicts, _, _), part, ok in zip(entries, todo, np.split(clear, np.cumsum(count)[:-1]), strict=True):
                verdicts[edges[part]] = np.where(ok, 1, 2)
        blocked = np.zeros(len(edges), bool)
        for verdicts, near, _ in entries:
            blocked |= near[edges] & (verdicts[edges] == 2)
        return blocked

    def _edges(self, nodes: np.ndarray) -> np.ndarray:
        """Edge ids along consecutive `nodes` (either direction)."""
        if len(nodes) < 2:
            return np.zeros(0, np.int64)
        return np.asarray(self.edge_ids[nodes[:-1], nodes[1:]]).ravel().astype(np.int64) - 1


def _stages(m: int) -> list[list[int]]:
    """Pose indices of an `m`-pose segment in checking order: the middle, the quarter points, the rest."""
    first = [m // 2]
    second = sorted({m // 4, (3 * m) // 4} - set(first))
    rest = [i for i in range(m) if i not in first and i not in second]
    return [s for s in (first, second, rest) if s]


def _chain(pred: np.ndarray, end: int) -> list[int]:
    out = [end]
    while pred[out[-1]] >= 0:
        out.append(int(pred[out[-1]]))
    return out[::-1]


def _park_all(c: Configs, scene: Scene) -> Configs:
    """Every object out of the way: the static roadmap sees walls only."""
    far = np.full_like(c.objects, 0.0)
    far[..., 0] = scene.spec.workspace.hi[0] + 100.0 + 10.0 * np.arange(scene.num_objects)
    return c._replace(objects=far)
