import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from envs.synthetic import Synthetic
from gtamp_jax import Box, voot
from gtamp_jax.problem import Transition
from gtamp_jax.tree import NO_CHILD, NO_PARENT


@dataclasses.dataclass(frozen=True)
class Walls:
    """Every κ is infeasible."""

    horizon: int = 3
    discount: float = 1.0
    kappa_dim: int = 2

    def space(self, depth):
        return Box([0.0, 0.0], [1.0, 1.0])

    def init_state(self):
        return jnp.zeros(())

    def step(self, state, depth, kappa):
        return Transition(state, jnp.float32(-1.0), jnp.bool_(False), jnp.bool_(False))


def test_reaches_feasible_kappa_where_uniform_widening_does_not():
    p = Synthetic("griewank", 10, horizon=2)
    res = voot.search(p, 400, seed=0)
    pwuct = voot.search(p, 400, seed=0, proposer="uniform")
    assert res.status in ("feasible", "goal") and res.best_return > 90.0  # bonus 100, Griewank-10 ≥ −50
    assert pwuct.status == "no feasible κ" and pwuct.best_return < 0
    assert np.all(np.diff(res.history) >= 0)


def test_infeasible_edges_never_recurse_and_widening_is_bounded():
    cfg = voot.VOOTConfig(delta=0.5)
    res = voot.search(Synthetic("rastrigin", 3, horizon=4), 300, seed=1, config=cfg)
    t = res.tree
    edges = np.arange(t.num_edges)
    assert np.all(t.edge_child[edges[~t.edge_feasible[edges]]] == NO_CHILD)
    parents = t.node_parent_edge[1 : t.num_nodes]
    assert np.all(parents != NO_PARENT) and np.all(t.edge_feasible[parents])
    nodes = np.arange(t.num_nodes)
    assert np.all(t.node_num_edges[nodes] <= np.maximum(1, cfg.delta * t.node_visits[nodes] + 1))
    assert res.num_infeasible == int(np.sum(~t.edge_feasible[edges]))


def test_same_seed_same_search():
    p = Synthetic("griewank", 3, horizon=3)
    a = voot.search(p, 150, seed=3)
    b = voot.search(p, 150, seed=3)
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.tree.edge_kappa[: a.tree.num_edges], b.tree.edge_kappa[: b.tree.num_edges])


def test_batched_search_spends_the_budget():
    res = voot.search(Synthetic("griewank", 3, horizon=2), 100, seed=0, batch=8)
    assert res.num_simulations == 100 and res.history.shape == (100,)
    assert res.best_return > 90.0  # at least one feasible κ (bonus 100, Griewank-3 ≥ −2)


def test_all_infeasible_gives_an_empty_plan_not_an_exception():
    res = voot.search(Walls(), 20, seed=0)
    assert res.status == "no feasible κ" and res.best_plan == [] and res.num_infeasible > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [({"budget": 0}, "budget must be"), ({"batch": 0}, "batch must be"), ({"delta": 0.0}, "delta must be"),
     ({"proposer": "doo"}, "proposer must be")],
)
def test_bad_input(kwargs, match):
    args = {"budget": 10, **kwargs}
    budget = args.pop("budget")
    with pytest.raises(ValueError, match=match):
        voot.search(Synthetic("griewank", 3), budget, **args)
    with pytest.raises(ValueError, match="discount must be"):
        voot.search(dataclasses.replace(Walls(), discount=-0.1), 10)
