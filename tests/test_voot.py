import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_problems import Bullseye, Corners, Lure, Needle, Ones, Trap, TwoStep, Unpadded, Walls

from envs.synthetic import Synthetic
from gtamp_jax import proposers, sequence_search, voot
from gtamp_jax.problem import Transition, kappa_dim, padded
from gtamp_jax.rollout import rollout
from gtamp_jax.tree import NO_CHILD, NO_PARENT, Tree

REFERENCE = voot.PRESETS["voot-reference"].options()  # the reference VOOT's driver, as flat options


def sequential(problem, budget, seed, cfg):
    """Algorithm 2 as a plain recursion over the same tree type, proposer and key schedule, with the
    driver's uncapped widening rules, `widen_last` (one lane: its last node, whatever `widen_at`),
    `graft` and VOO's restarts."""
    geometry = padded(problem)
    proposer = proposers.make(cfg.proposal, geometry)
    tree = Tree(kappa_dim(problem))
    tree.add_root()
    states = {0: problem.init_state()}
    key = jax.random.key(seed)
    best = {"return": -np.inf, "plan": []}

    def widens(node):
        n = tree.node_num_edges[node]
        edges = tree.node_edges[node, :n]
        if n == 0 or not tree.edge_feasible[edges].any():
            return True
        if cfg.widening.max_width and n >= cfg.widening.max_width:
            return False
        if cfg.widening.kind == "seed":
            return n <= cfg.widening.delta * tree.node_visits[node] ** cfg.widening.alpha
        if not tree.edge_feasible[edges[-1]]:
            return True
        if tree.node_reevals[node] < cfg.widening.w * cfg.widening.decay ** tree.node_depth[node]:
            tree.node_reevals[node] += 1
            return False
        tree.node_reevals[node] = 0
        return True

    def evaluate(node, kappa):
        out = problem.step(states[node], jnp.int32(tree.node_depth[node]), jnp.asarray(kappa[0]))
        feasible, goal = bool(out.feasible), bool(out.goal)
        edge = int(tree.add_edges([node], kappa, [float(out.reward)], [feasible], [goal])[0])
        child = None
        if feasible and not goal:
            child = int(tree.add_children([edge])[0])
            states[child] = out.state
        return edge, child

    def graft(node):
        depth = int(tree.node_depth[node])
        if not cfg.expansion.graft or depth >= min(problem.horizon, len(best["plan"])):
            return []
        edge, child = evaluate(node, best["plan"][depth][None])
        return [edge] + ([] if child is None else graft(child))

    def expand(node):
        nonlocal key
        depth = int(tree.node_depth[node])
        key, sub = jax.random.split(key)
        u = proposer.propose(sub, tree, np.array([node]), np.array([depth]))
        edge, child = evaluate(node, geometry.from_unit(np.array([depth]), np.clip(u, 0, 1)))
        proposer.added(np.array([node]), np.array([edge]))
        if child is None:
            return [edge]
        return [edge] + (simulate(child, True) if cfg.expansion.kind == "chain" else graft(child))

    def simulate(node, fresh):
        depth = int(tree.node_depth[node])
        if depth >= problem.horizon or (fresh and cfg.expansion.kind == "single"):
            return []
        if widens(node):
            return expand(node)
        edge = tree.select(node, cfg.selection.c)
        child = int(tree.edge_child[edge])
        if child == NO_CHILD or tree.node_depth[child] >= problem.horizon:
            return expand(node) if cfg.widening.widen_last else [edge]
        return [edge] + simulate(child, False)

    for _ in range(budget):
        path = simulate(0, False)
        value = tree.backup(path, 0.0, problem.discount, cfg.selection.backup)
        if path and value > best["return"]:
            best["return"], best["plan"] = value, [tree.edge_kappa[e] for e in path if tree.edge_feasible[e]]
    return tree


@pytest.mark.slow
@pytest.mark.parametrize(
    "problem, overrides",
    [
        ("griewank", {}),
        ("griewank", {"expansion": "chain", "widening": "seed"}),
        ("griewank", {"restart": 5}),
        ("griewank", {"widening": "seed", "c": 0.5, "backup": "mean"}),
        ("griewank", {"proposer": "doo", "expansion": "chain", "widening": "reevaluate", "w": 2.0}),
        ("twostep", {"proposer": "randdoo", "c": 0.2}),
        ("twostep", {**voot.PRESETS["pw-uct"].options(), "delta": 0.3}),
    ],
)
def test_batch_of_one_is_the_sequential_algorithm(problem, overrides):
    """The batched driver at K = 1 is the plain recursion, on problems where every part of it runs:
    re-selection of known κ, several feasible κ at a node, the backups (uniform and randomised-DOO κ are
    feasible often enough on TwoStep)."""
    p = Synthetic("griewank", 3, horizon=3) if problem == "griewank" else TwoStep()
    cfg = voot.VOOTConfig(batch=1).replace(**overrides)
    res = voot.search(p, 80, seed=4, config=cfg)
    ref = sequential(p, 80, 4, cfg)
    t = res.tree
    assert (t.edge_visits[: t.num_edges] > 1).any()
    assert problem == "griewank" or (t.node_num_feasible[: t.num_nodes] >= 2).any()
    assert (t.num_nodes, t.num_edges) == (ref.num_nodes, ref.num_edges)
    np.testing.assert_allclose(t.edge_kappa[: t.num_edges], ref.edge_kappa[: ref.num_edges], rtol=1e-6)
    np.testing.assert_array_equal(t.edge_node[: t.num_edges], ref.edge_node[: ref.num_edges])
    np.testing.assert_array_equal(t.edge_visits[: t.num_edges], ref.edge_visits[: ref.num_edges])
    np.testing.assert_allclose(t.edge_q[: t.num_edges], ref.edge_q[: ref.num_edges], rtol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize(
    "proposer, form", [("voo", "sampling"), ("voo", "optimistic"), ("doo", "sampling"), ("randdoo", "sampling")]
)
def test_finds_the_two_depth_optimum(proposer, form):
    res = voot.search(TwoStep(), 1000, seed=0, proposer=proposer, form=form, expansion="chain", c=0.3)
    assert res.status == "goal" and res.best_return > 1.95  # within 0.22 of the optimum at each depth
    k0, k1 = res.best_plan
    np.testing.assert_allclose(k0, [0.3, 0.8], atol=0.22)
    np.testing.assert_allclose(k1, 1.0 - k0, atol=0.22)


@pytest.mark.slow
def test_a_node_keeps_widening_past_the_old_cap_and_reaches_an_optimum_that_needs_many_kappa():
    for seed in range(2):
        res = voot.search(Bullseye(), 1500, seed=seed)
        capped = voot.search(Bullseye(), 1500, seed=seed, max_width=64)
        assert res.tree.node_num_edges[0] == 1500 and res.status == "goal"
        assert capped.tree.node_num_edges[0] == 64 and capped.status == "feasible" and capped.best_return < -0.02


def test_where_no_node_reaches_the_old_cap_the_search_is_the_capped_one_draw_for_draw():
    p = Synthetic("griewank", 3, horizon=3)
    a, b = voot.search(p, 60, seed=2), voot.search(p, 60, seed=2, max_width=64)
    t, u = a.tree, b.tree
    assert t.node_num_edges[: t.num_nodes].max() < 64
    np.testing.assert_array_equal(t.edge_kappa[: t.num_edges], u.edge_kappa[: u.num_edges])
    np.testing.assert_array_equal(a.history, b.history)


@pytest.mark.slow
def test_with_widen_last_every_simulation_evaluates_a_new_kappa_and_without_it_the_empty_ones_are_counted():
    rule = {"graft": False, "widening": "seed", "delta": 1.0, "alpha": 0.5}
    on = voot.search(Ones(horizon=3), 300, seed=0, widen_last=True, **rule)
    off = voot.search(Ones(horizon=3), 300, seed=0, widen_last=False, **rule)
    assert on.num_empty == 0 and on.num_evaluations == 300 and on.fresh.all()
    assert off.num_empty == 300 - off.num_evaluations > 100 and off.num_empty == int((~off.fresh).sum())


@pytest.mark.slow
def test_batched_walks_that_would_try_nothing_new_spread_over_their_paths_instead_of_one_last_node():
    """Once plans reach the horizon every walk would re-use known κ; with `widen_at = "last"` all K lanes
    widen the same last node, which takes nearly every new κ; with "spread" only the first does and the
    others widen their paths' nodes furthest behind, so the depths share the κ and the plans are better.
    At ω = 0.3 both seeds reach the horizon early (at ω = 0.1 seed 0's plans get there late, and its
    last node takes 38% of the κ instead of 90%)."""
    p = Synthetic("griewank", 3, horizon=4)
    for seed in range(2):
        last = voot.search(p, 1200, seed=seed, batch=8, widen_at="last", omega=0.3)
        spread = voot.search(p, 1200, seed=seed, batch=8, widen_at="spread", omega=0.3)
        shares = []
        for res in (last, spread):
            t = res.tree
            deepest = t.node_depth[: t.num_nodes] == 3
            shares.append(t.node_num_edges[: t.num_nodes][deepest].sum() / t.num_edges)
            assert res.num_empty == 0
        assert shares[0] > 0.85 and shares[1] < 0.75, shares
        assert spread.best_return >= last.best_return


def _barren_root(points: np.ndarray, rewards: np.ndarray, feasible: np.ndarray) -> Tree:
    tree = Tree(2)
    tree.add_root()
    n = len(points)
    edges = tree.add_edges(np.zeros(n, np.int64), points.astype(np.float32), rewards, feasible, np.zeros(n, bool))
    tree.edge_q[edges] = rewards  # what the backups of these one-step walks leave
    return tree


def test_a_node_with_no_feasible_kappa_whose_best_stopped_rising_restarts_its_voo_from_uniform_draws():
    """The node's best κ came first and 35 κ after it scored no higher: with `restart` = 10 its VOO
    forgets them and proposes over the whole box; without, it samples the best κ's small cell; a node
    with a feasible κ never restarts."""
    grid = np.stack(np.meshgrid(np.linspace(0.05, 0.15, 6), np.linspace(0.05, 0.15, 6)), -1).reshape(-1, 2)
    grid = np.concatenate([[[0.1, 0.1]], grid[np.linalg.norm(grid - 0.1, axis=1) > 1e-6]])
    rewards = np.where(np.arange(len(grid)) == 0, -0.5, -1.0)
    geometry = padded(Walls())
    nodes, depth = np.zeros(512, np.int64), np.zeros(512, np.int64)
    barren = _barren_root(grid, rewards, np.zeros(len(grid), bool))
    fresh = proposers.make(voot.Proposal(omega=0.0, restart=10), geometry).propose(
        jax.random.key(0), barren, nodes, depth
    )
    kept = proposers.make(voot.Proposal(omega=0.0, restart=0), geometry).propose(
        jax.random.key(0), barren, nodes, depth
    )
    live = _barren_root(grid, rewards, np.arange(len(grid)) == 0)
    alive = proposers.make(voot.Proposal(omega=0.0, restart=10), geometry).propose(
        jax.random.key(0), live, nodes, depth
    )
    quadrants = np.histogram2d(fresh[:, 0], fresh[:, 1], bins=2, range=[[0, 1], [0, 1]])[0] / 512
    assert np.all(np.abs(quadrants - 0.25) < 0.07), quadrants
    for near in (kept, alive):
        assert np.abs(near - 0.1).max() < 0.05


def test_omega_decay_spreads_a_nodes_first_kappa_and_falls_to_omega_by_its_horizon():
    """36 feasible κ crowd a corner, the best at (0.1, 0.1); with ω = 0 VOO samples its small cell. With
    `omega_decay` = 360 the node's ω is 1 − 36/360 = 0.9: nine in ten proposals are uniform; with 36 it
    has fallen to ω at this node's κ count, as with the decay off."""
    grid = np.stack(np.meshgrid(np.linspace(0.05, 0.15, 6), np.linspace(0.05, 0.15, 6)), -1).reshape(-1, 2)
    grid = np.concatenate([[[0.1, 0.1]], grid[np.linalg.norm(grid - 0.1, axis=1) > 1e-6]])
    rewards = np.where(np.arange(len(grid)) == 0, -0.5, -1.0)
    tree = _barren_root(grid, rewards, np.ones(len(grid), bool))
    geometry = padded(Walls())
    nodes, depth = np.zeros(2048, np.int64), np.zeros(2048, np.int64)

    def far(decay):
        voo = proposers.make(voot.Proposal(omega=0.0, restart=0, omega_decay=decay), geometry)
        u = voo.propose(jax.random.key(1), tree, nodes, depth)
        return np.mean(np.abs(u - 0.1).max(axis=1) > 0.1)

    assert 0.9 * 0.96 - 0.04 < far(360) < 0.9 * 0.96 + 0.04
    assert far(36) == far(0) == 0.0


def test_a_fresh_node_continues_with_the_best_plans_kappa():
    """Grafted edges copy the best plan's κ at their depth (VOO never proposes the same float twice), and
    each is evaluated from its own node's state: TwoStep's depth-1 reward depends on the κ before it."""
    res = voot.search(TwoStep(), 200, seed=0)
    t = res.tree
    assert res.num_grafted > 0 and res.status == "goal"
    below = [e for e in range(t.num_edges) if t.node_depth[t.edge_node[e]] == 1]
    first = [int(t.node_edges[n, 0]) for n in range(t.num_nodes) if t.node_depth[n] == 1 and t.node_num_edges[n]]
    copied = [e for e in first if any((t.edge_kappa[e] == t.edge_kappa[f]).all() for f in below if f < e)]
    assert len(copied) == res.num_grafted
    rewards = {float(t.edge_reward[e]) for e in copied}
    assert len(rewards) > 1  # the same κ scored from different states
    plain = voot.search(TwoStep(), 200, seed=0, graft=False)
    assert plain.num_grafted == 0


@pytest.mark.slow
def test_reaches_feasible_kappa_where_uniform_widening_does_not():
    p = Synthetic("griewank", 10, horizon=2)
    res = voot.search(p, 400, seed=0)
    pwuct = voot.search(p, 400, seed=0, config=voot.preset("pw-uct"))
    assert res.status in ("feasible", "goal") and res.best_return > 90.0  # bonus 100, Griewank-10 ≥ −50
    assert pwuct.status == "no feasible κ" and pwuct.best_return < 0
    assert np.all(np.diff(res.history) >= 0)


@pytest.mark.parametrize("expansion", ["chain", "single"])
def test_infeasible_edges_never_recurse_and_widening_is_bounded(expansion):
    cfg = voot.VOOTConfig.of(widening="seed", delta=0.5, expansion=expansion, batch=4)
    res = voot.search(Synthetic("rastrigin", 3, horizon=4), 300, seed=1, config=cfg)
    t = res.tree
    edges = np.arange(t.num_edges)
    assert np.all(t.edge_child[edges[~t.edge_feasible[edges]]] == NO_CHILD)
    parents = t.node_parent_edge[1 : t.num_nodes]
    assert np.all(parents != NO_PARENT) and np.all(t.edge_feasible[parents])
    for node in range(t.num_nodes):  # a node of only infeasible κ widens freely; after its first feasible one,
        kinds = t.edge_feasible[t.node_edges[node, : t.node_num_edges[node]]]  # |A| ≤ δ·N (+ lanes in flight)
        if kinds.any():
            assert len(kinds) - np.argmax(kinds) - 1 <= cfg.widening.delta * t.node_visits[node] + cfg.batch
    assert res.num_infeasible == int(np.sum(~t.edge_feasible[edges])) and res.num_evaluations == t.num_edges


@pytest.mark.slow
def test_reevaluation_widening_samples_anew_when_the_newest_kappa_is_spent():
    res = voot.search(Ones(), 200, seed=0, expansion="chain", widening="reevaluate", w=3.0, decay=0.5)
    t = res.tree
    assert t.node_visits[0] == 200 and t.node_num_edges[0] == 50  # one new κ, then 3 re-evaluations
    depth_one = t.node_depth[: t.num_nodes] == 1
    assert np.all(t.node_reevals[: t.num_nodes][depth_one] <= 2)  # 3·0.5 = 1.5 re-evaluations per κ
    visits, edges = t.node_visits[: t.num_nodes][depth_one], t.node_num_edges[: t.num_nodes][depth_one]
    np.testing.assert_array_equal(edges, -(-visits // 3))


def test_same_seed_same_search():
    p = Synthetic("griewank", 3, horizon=3)
    a = voot.search(p, 150, seed=3, batch=4)
    b = voot.search(p, 150, seed=3, batch=4)
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.tree.edge_kappa[: a.tree.num_edges], b.tree.edge_kappa[: b.tree.num_edges])


@pytest.mark.slow
def test_batched_search_spends_the_budget():
    res = voot.search(Synthetic("griewank", 3, horizon=2), 100, seed=0, batch=8)
    assert res.num_simulations == 100 and res.history.shape == (100,)
    assert res.best_return > 90.0  # at least one feasible κ (bonus 100, Griewank-3 ≥ −2)


def test_rollout_returns_the_discounted_rewards_to_the_horizon():
    p = Ones()
    geometry = padded(p)
    states = jnp.zeros(3, jnp.int32)
    values = rollout(p, 4, geometry, jax.random.split(jax.random.key(0), 3), states, jnp.array([0, 3, 5], jnp.int32))
    gamma = p.discount
    want = [sum(gamma**i for i in range(4)), sum(gamma**i for i in range(3)), 1.0]  # steps left: 4 of 6, 3, 1
    np.testing.assert_allclose(values, want, rtol=1e-6)


def test_rollout_values_leaves_at_the_depth_limit():
    res = voot.search(Ones(), 20, seed=0, expansion="chain", max_depth=2, rollout=10)
    assert res.num_rollout_steps == 20 * 4  # every simulation reaches depth 2 and rolls out the 4 steps left
    g = Ones().discount
    np.testing.assert_allclose(res.tree.edge_q[0], 1 + g + g**2 * sum(g**i for i in range(4)), rtol=1e-6)
    assert len(res.best_plan) == 2  # roll-out κ never enter the plan


def test_screened_rollouts_reach_the_horizon_where_uniform_ones_die_at_once():
    # A uniform κ of Corners passes with probability 0.0081, so unscreened roll-outs end at their
    # first step; screened as the tree's κ are (100 tries a part), each runs to the horizon and values
    # its fresh edge at every reward still to come: 1 a step, so Q = horizon − depth on every edge.
    problem = Corners(horizon=6)
    screened = voot.search(problem, 30, seed=0, attempts=100, rollout=10)
    plain = voot.search(problem, 30, seed=0, attempts=100)
    for res in (screened, plain):
        assert res.num_infeasible == 0
    t = screened.tree
    depth = t.node_depth[t.edge_node[: t.num_edges]]
    np.testing.assert_allclose(t.edge_q[: t.num_edges], problem.horizon - depth)
    q = plain.tree.edge_q[: plain.tree.num_edges]
    assert np.any(q < problem.horizon - plain.tree.node_depth[plain.tree.edge_node[: plain.tree.num_edges]])


def test_root_switching_commits_to_the_best_child():
    p = Synthetic("rastrigin", 3, horizon=4)
    res = voot.search(p, 300, seed=0, n_switch=2)
    t = res.tree
    assert res.root_switches and len(res.best_plan) >= len(res.root_switches)
    first = int(t.node_edges[0, np.argmax(t.edge_q[t.node_edges[0, : t.node_num_edges[0]]])])
    np.testing.assert_array_equal(res.best_plan[0], t.edge_kappa[first])


@pytest.mark.parametrize("count", [[5], [16, 1, 16], [10, 12, 9, 3], [3, 17, 2]])
def test_archives_are_packed_into_pools_in_order_each_once_and_within_its_size(count):
    groups = proposers._packed(np.array(count), 16)
    np.testing.assert_array_equal(np.concatenate(groups), np.arange(len(count)))
    assert all(len(g) == 1 or np.sum(np.array(count)[g]) <= 16 for g in groups)


def test_archives_past_one_pool_are_asked_in_several_calls_and_draw_the_same():
    """Three nodes hold 10, 12 and 9 κ: a pool of 16 rows asks them in three calls, one of 64 in one,
    with the same draws; a pool too small for an archive grows to hold it."""
    tree = Tree(2)
    tree.add_root()
    rng = np.random.default_rng(0)
    root = tree.add_edges(
        np.zeros(2, np.int64), rng.random((2, 2), np.float32), np.zeros(2), np.ones(2, bool), np.zeros(2, bool)
    )
    nodes = np.concatenate([[0], tree.add_children(root)])
    for node, n in zip(nodes, [10, 12, 9], strict=True):
        edges = tree.add_edges(
            np.full(n, node), rng.random((n, 2), np.float32), rng.random(n), np.ones(n, bool), np.zeros(n, bool)
        )
        tree.edge_q[edges] = tree.edge_reward[edges]
    lanes = np.repeat(nodes, 4)
    geometry = padded(Walls())

    def draws(pool):
        voo = proposers.make(voot.Proposal(omega=0.2, restart=0), geometry, lanes=len(lanes), pool=pool)
        return voo.propose(jax.random.key(3), tree, lanes, np.zeros(len(lanes), np.int64)), voo.pool

    (small, grown), (large, _) = draws(8), draws(64)
    np.testing.assert_array_equal(small, large)
    assert grown >= 12  # at least the largest archive (a larger pool compiled before is reused)


def test_a_batched_root_switch_waits_for_the_simulations_one_lane_would_have_sent_below_the_root():
    """32 lanes fill a fresh root with 32 κ at once; the switch waits until the root has sent the
    ((10 − 1)/0.3) − 10 = 20 simulations below them that seed widening needs one lane at a time."""
    p = Ones()
    cfg = dict(n_switch=10, widening="seed", delta=0.3, alpha=1.0, graft=False, widen_last=False)
    one = voot.search(p, 200, seed=0, **cfg)
    many = voot.search(p, 256, seed=0, batch=32, **cfg)
    assert one.root_switches[0] >= 31  # the 10th κ needs 30 visits before it under |A| ≤ 0.3·N
    assert many.root_switches[0] == 64  # not 32: the first batch only widened the fresh root
    t = many.tree
    assert t.node_visits[0] - t.node_num_edges[0] >= 20


@pytest.mark.slow
def test_a_stalled_root_switch_is_undone_and_its_edge_closed():
    escaped = trapped = 0
    for seed in range(8):
        kept = voot.search(Trap(), 200, seed=seed, omega=0.0, n_switch=2, **REFERENCE)
        back = voot.search(Trap(), 200, seed=seed, omega=0.0, n_switch=2, n_back=20, **REFERENCE)
        assert kept.root_backs == [] and back.root_backs
        t = back.tree
        root = t.node_edges[0, : t.node_num_edges[0]]
        assert np.sum(np.isneginf(t.edge_q[root])) >= 1  # the edges given up stay closed
        assert all(b - s >= 20 for s, b in zip(back.root_switches, back.root_backs, strict=False))
        if kept.status == "feasible":  # switched into the dead end's side and stayed there
            trapped += 1
            escaped += back.status == "goal" and back.best_return == pytest.approx(1.9)
    assert trapped >= 2 and escaped >= trapped - 1
    with pytest.raises(ValueError, match="n_back=5 undoes root switches and needs n_switch >= 1"):
        voot.search(Trap(), 10, n_back=5)


@pytest.mark.slow
def test_a_dead_end_loses_its_optimistic_value_and_the_search_leaves_it():
    trapped = 0
    for seed in range(6):
        kept = voot.search(Trap(), 200, seed=seed, omega=0.0, **REFERENCE)
        if kept.tree.edge_kappa[0, 0] >= 0.5:  # the first κ missed the trap: nothing to leave
            continue
        trapped += 1
        left = voot.search(Trap(), 200, seed=seed, omega=0.0, dead_end=4, **REFERENCE)
        assert kept.status == "feasible" and kept.best_return == pytest.approx(1.0)
        assert left.status == "goal" and left.best_return == pytest.approx(1.9)
        t = left.tree
        root = t.node_edges[0, : t.node_num_edges[0]]
        dead = [
            e
            for e in root
            if t.edge_child[e] >= 0
            and t.node_num_edges[t.edge_child[e]] >= 4
            and t.node_num_feasible[t.edge_child[e]] == 0
        ]
        assert dead and all(t.edge_q[e] == pytest.approx(1.0 - 2.0) for e in dead)
    assert trapped >= 2


@pytest.mark.slow
def test_a_dead_end_threshold_scaled_by_the_tries_nodes_needed_spares_live_nodes():
    """Every Needle node is live but needs about 10 uniform tries for its first feasible κ: a fixed
    threshold of 3 declares most of them dead and the chain stalls; scaled, it grows past 10."""
    needle = Needle(width=0.1, horizon=8)
    capped = {**REFERENCE, "max_width": 64}  # uncapped, the reference rule never gets this deep in 400 simulations
    fixed = [len(voot.search(needle, 400, seed=s, omega=1.0, dead_end=3, **capped).best_plan) for s in range(4)]
    scaled = [
        len(voot.search(needle, 400, seed=s, omega=1.0, dead_end=3, dead_end_scale=3.0, **capped).best_plan)
        for s in range(4)
    ]
    assert min(scaled) > max(fixed)


def test_all_infeasible_gives_an_empty_plan_not_an_exception():
    res = voot.search(Walls(), 20, seed=0)
    assert res.status == "no feasible κ" and res.best_plan == [] and res.num_infeasible > 0


def test_saved_search_loads_back(tmp_path):
    res = voot.search(Synthetic("griewank", 3, horizon=3), 50, seed=0)
    res.save(tmp_path / "tree.npz")
    tree, extra = Tree.load(tmp_path / "tree.npz")
    assert (tree.num_nodes, tree.num_edges) == (res.tree.num_nodes, res.tree.num_edges)
    np.testing.assert_array_equal(tree.edge_q[: tree.num_edges], res.tree.edge_q[: res.tree.num_edges])
    np.testing.assert_array_equal(extra["state_0"], res.states.depth)
    np.testing.assert_array_equal(extra["best_plan"], np.asarray(res.best_plan).reshape(-1, 3))


def test_the_best_goal_plan_is_kept_beside_a_better_return_that_reaches_no_goal():
    res = voot.search(Lure(), 100, seed=0, omega=1.0)  # uniform proposals: both branches get κ
    assert res.status == "goal" and res.best_return >= 2.0
    assert len(res.best_plan) == 1 and res.best_plan[0][0] < 0.5  # the lure, without its infeasible last κ
    assert res.goal_return == pytest.approx(1.5) and len(res.goal_plan) == 2 and res.goal_plan[0][0] >= 0.5
    assert voot.search(Walls(), 8, seed=0).goal_plan == [] and voot.search(Walls(), 8, seed=0).goal_return is None


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"budget": 0}, "budget must be"),
        ({"batch": 0}, "batch must be"),
        ({"delta": 0.0}, "delta must be"),
        ({"proposer": "cma"}, "proposer must be"),
        ({"expansion": "all"}, "expansion must be"),
        ({"rollout": -1}, "rollout must be"),
        ({"dead_end": -1}, "dead_end must be"),
        ({"first_level": 17}, r"first_level must be in \[0, 16\]"),
        ({"first_level": 0, "proposer": "uniform"}, "first_level=0 has no effect"),
        ({"dead_end_scale": 2.0}, "dead_end_scale=2.0 has no effect with dead_end=0"),
        ({"restart": -1}, "restart must be an integer >= 0"),
        ({"restart": 0, "proposer": "doo"}, "restart=0 has no effect"),
        ({"omega_decay": -1}, "omega_decay must be an integer >= 0"),
        ({"omega_decay": 10, "proposer": "uniform"}, "omega_decay=10 has no effect"),
        ({"widen_at": "first"}, "widen_at must be 'last' or 'spread'"),
        ({"widen_at": "last", "widen_last": False}, "widen_at='last' has no effect"),
        ({"attempts": 0}, "attempts must be"),
        ({"attempts": 4, "proposer": "doo"}, "attempts must be 1 with proposer 'doo'"),
        ({"attempts": 4}, "needs problem.screen"),
        ({"rollout_motion": "planned"}, "rollout_motion must be 'checked' or 'estimated'"),
        ({"rollout_motion": "estimated"}, "applies to roll-outs; set rollout >= 1"),
        ({"rollout_motion": "estimated", "rollout": 4}, r"needs problem.estimated\(\)"),
    ],
)
def test_bad_settings(kwargs, match):
    args = {"budget": 10, **kwargs}
    budget = args.pop("budget")
    with pytest.raises(ValueError, match=match):
        voot.search(Synthetic("griewank", 3), budget, **args)


@dataclasses.dataclass(frozen=True)
class Broken(Walls):
    fault: str = "reward"

    def step(self, state, depth, kappa):
        reward, feasible, new = jnp.float32(0.0), jnp.bool_(True), state
        if self.fault == "reward":
            reward = jnp.zeros(3)
        elif self.fault == "feasible":
            feasible = jnp.float32(1.0)
        elif self.fault == "state":
            new = jnp.zeros(2)
        elif self.fault == "tuple":
            return state, reward, feasible, feasible
        return Transition(new, reward, feasible, jnp.bool_(False))


@pytest.mark.parametrize(
    "fault, match",
    [
        ("reward", r"Transition.reward must be a floating scalar"),
        ("feasible", r"Transition.feasible must be a bool"),
        ("state", r"Transition.state is float32\[2\]"),
        ("tuple", "must return a Transition"),
    ],
)
def test_a_problem_with_wrong_shapes_fails_naming_the_field(fault, match):
    with pytest.raises(ValueError, match=match):
        voot.search(Broken(fault=fault), 10)
    with pytest.raises(ValueError, match="discount must be"):
        voot.search(dataclasses.replace(Walls(), discount=-0.1), 10)


def test_the_planners_and_the_problem_protocol_import_from_the_top_level():
    import gtamp_jax

    assert gtamp_jax.voot is voot and gtamp_jax.sequence_search is sequence_search
    assert gtamp_jax.Transition is Transition and gtamp_jax.Problem.__module__ == "gtamp_jax.problem"


def test_a_misspelt_option_names_the_nearest_one_in_both_planners():
    with pytest.raises(TypeError, match=r"voot.search: unknown option 'omgea' \(did you mean 'omega'\?\); allowed: "):
        voot.search(Walls(), 10, omgea=0.3)
    with pytest.raises(TypeError, match=r"sequence_search.search: unknown option 'bacth' \(did you mean 'batch'\?\)"):
        sequence_search.search(Walls(), 10, bacth=2)


def test_a_problem_without_kappa_dim_is_padded_to_its_widest_operator():
    res = voot.search(Unpadded(), 200, seed=0)
    assert res.tree.kappa_dim == 3 and res.status == "goal"
    assert res.best_return > 1.8
    seq = sequence_search.search(Unpadded(), 200, seed=0)
    assert seq.tree.kappa_dim == 3 and seq.status == "goal" and seq.best_return > 1.8
    with pytest.raises(ValueError, match=r"problem.space\(1\) has 3 dims but problem.kappa_dim is 2; raise kappa_dim"):
        voot.search(Narrow(), 10)


@dataclasses.dataclass(frozen=True)
class Narrow(Unpadded):
    kappa_dim: int = 2


SHARDED = """
import jax, json
from envs.synthetic import Synthetic
from gtamp_jax import voot, evaluate
assert jax.device_count() == 2
p = Synthetic("griewank", 3, horizon=3)
a = voot.search(p, 60, seed=1, batch=4, shard=True)
b = voot.search(p, 60, seed=1, batch=4)
fn = evaluate.evaluator(p, shard=True)
same = a.history.tolist() == b.history.tolist()
print(json.dumps([type(fn).__name__, a.best_return, b.best_return, same, a.num_evaluations == b.num_evaluations]))
"""


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_sharding_the_evaluator_over_two_devices_keeps_the_answers():
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    proc = subprocess.run([sys.executable, "-c", SHARDED], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    kind, a, b, same_history, same_count = json.loads(proc.stdout.strip().splitlines()[-1])
    assert kind == "Sharded" and a == pytest.approx(b, abs=1e-4) and same_history and same_count


@pytest.mark.slow
@pytest.mark.parametrize("proposer", ["voo", "uniform", "randdoo"])
def test_screening_tries_each_part_of_a_kappa_until_it_passes(proposer):
    # A part passes with probability 0.09, a whole κ with 0.0081: unscreened, nearly every κ is a dead
    # end; screened part by part with 100 tries each, a part fails all of them with probability 1e-4.
    # Randomised DOO tries inside its chosen cell only, and some cells hold no feasible κ at all.
    problem = Corners()
    plain = voot.search(problem, 40, seed=0, proposer=proposer)
    screened = voot.search(problem, 40, seed=0, proposer=proposer, attempts=100)
    assert plain.num_infeasible > 30 and plain.num_screened == 0
    new = screened.num_evaluations - screened.num_grafted  # grafted transitions re-use the best plan's κ
    assert screened.status == "goal" and screened.num_screened >= 100 * new
    if proposer == "randdoo":
        assert screened.num_infeasible < plain.num_infeasible / 3
    else:
        assert screened.num_infeasible == 0
        assert np.all(screened.tree.edge_kappa[: screened.tree.num_edges] < problem.edge)


def test_screening_one_part_at_a_time_beats_screening_the_whole_kappa():
    # The same feasible set, declared as one part: 100 tries of the whole κ (1 − 0.0081)^100 ≈ 0.44 miss.
    whole = dataclasses.replace(Corners(), parts_per_kappa=2)
    one = voot.search(_OnePart(), 40, seed=0, proposer="uniform", attempts=100)
    parts = voot.search(whole, 40, seed=0, proposer="uniform", attempts=100)
    assert one.num_infeasible > 5 and parts.num_infeasible == 0


@dataclasses.dataclass(frozen=True)
class _OnePart(Corners):
    def parts(self, depth):
        return 1

    def screen(self, state, depth, kappa):
        return (super().screen(state, depth, kappa) == self.parts_per_kappa).astype(jnp.int32)


class _Low:
    """A guide that proposes 0.1 in every coordinate: inside every part's corner."""

    def propose(self, key, states, depth):
        return np.full((len(depth), 4), 0.1, np.float32)


@pytest.mark.slow
def test_screening_with_batches_and_a_guide_keeps_the_budget_and_screens_the_guides_kappa_too():
    res = voot.search(Corners(horizon=3), 64, seed=1, batch=8, attempts=20, guide=_Low(), p=0.5)
    assert res.num_simulations == 64 and len(res.history) == 64 and res.num_infeasible == 0
    kappa = res.tree.edge_kappa[: res.tree.num_edges]
    assert np.isclose(kappa, 0.1).all(-1).any()
