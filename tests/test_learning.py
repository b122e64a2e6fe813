"""Learning from search: datasets from trees, the sampler and Q model, checkpoints, and their use in VOOT."""

import jax
import numpy as np
import pytest

from envs.tracking import Tracking
from experiments import cli
from gtamp_jax import voot
from gtamp_jax.learning import QPrior, Sampler, TrainConfig, dataset, fit, load_checkpoint, models, save_checkpoint
from gtamp_jax.learning.dataset import Dataset
from gtamp_jax.problem import padded
from gtamp_jax.tree import Tree

pytestmark = pytest.mark.timeout(300)


def _known(problem: Tracking, n: int, seed: int, noise: float = 0.02) -> Dataset:
    """States spread over the cube and, at each, a near-optimal κ (feasible) and a uniform one (mostly not)."""
    rng = np.random.default_rng(seed)
    last = rng.uniform(size=(n, problem.dim)).astype(np.float32)
    good = np.clip(problem.optimum_unit(last) + noise * rng.normal(size=last.shape), 0, 1)
    bad = rng.uniform(size=last.shape)
    unit = np.concatenate([good, bad]).astype(np.float32)
    states = jax.tree.map(
        lambda a: np.concatenate([a, a]),
        problem.init_state()._replace(depth=np.zeros(n, np.int32), last=last, doomed=np.zeros(n, bool)),
    )
    box = problem.space(0)
    q = problem.q_star(states, states.depth, box.lo + unit * (box.hi - box.lo))
    reward_ok = q > 0
    return Dataset(
        np.concatenate([last, last]),
        np.zeros(2 * n, np.int32),
        unit,
        q.astype(np.float32),
        reward_ok,
        np.zeros(2 * n, np.int32),
    )


@pytest.mark.slow
def test_a_dataset_from_a_tree_round_trips_through_its_file(tmp_path):
    problem = Tracking("griewank", 3, 3)
    res = voot.search(problem, 60, seed=0)
    data = dataset.from_tree(problem, res.tree, res.states, instance=7)
    assert len(data) == res.tree.num_edges and data.features.shape == (len(data), 3)
    assert np.all((data.kappa >= 0) & (data.kappa <= 1)) and np.all(data.instance == 7)
    np.testing.assert_array_equal(data.feasible, res.tree.edge_feasible[: len(data)])
    dataset.save(tmp_path / "d.npz", data, {"budget": 60})
    back, config = dataset.load(tmp_path / "d.npz")
    assert config == {"budget": 60}
    for a, b in zip(data, back, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        dataset.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a gtamp-jax dataset"):
        dataset.load(tmp_path / "other.npz")


@pytest.mark.slow
def test_training_learns_where_the_optimum_moves_with_the_state():
    problem = Tracking("griewank", 3, 1)
    train, val = _known(problem, 768, 0), _known(problem, 256, 1)
    used = padded(problem).used
    ckpt = fit(
        TrainConfig("sampler", (64, 64), components=2, lr=3e-3, batch=64, epochs=150, patience=40, top=1.0),
        train,
        val,
        used,
        1,
        progress=False,
    )
    assert ckpt.meta["best_val"] < ckpt.meta["initial_val"] - 2.0
    test = _known(problem, 256, 2)
    last = test.features[:256]
    u = np.asarray(models.sampler_sample(ckpt.spec, ckpt.params, jax.random.key(0), last, np.zeros(256, np.int32)))
    learned = np.linalg.norm(u - problem.optimum_unit(last), axis=-1)
    blind = np.linalg.norm(np.random.default_rng(3).uniform(size=u.shape) - problem.optimum_unit(last), axis=-1)
    assert np.median(learned) < 0.3 * np.median(blind)
    q = fit(TrainConfig("q", (64, 64), lr=3e-3, batch=64, epochs=150, patience=40), train, val, used, 1, progress=False)
    assert q.meta["best_val"] < 0.5 * q.meta["initial_val"]


def test_p_one_reproduces_the_unguided_search_draw_for_draw():
    problem = Tracking("griewank", 3, 4)

    class Everywhere:
        def propose(self, key, states, depth):
            return np.full((len(depth), 3), 0.5)

    plain = voot.search(problem, 80, seed=3)
    guided = voot.search(problem, 80, seed=3, guide=Everywhere(), p=1.0)
    n = plain.tree.num_edges
    assert guided.tree.num_edges == n
    np.testing.assert_array_equal(plain.tree.edge_kappa[:n], guided.tree.edge_kappa[:n])
    always = voot.search(problem, 16, seed=3, guide=Everywhere(), p=0.0)
    box = problem.space(0)
    kappa = always.tree.edge_kappa[: always.tree.num_edges]
    np.testing.assert_allclose(kappa, np.broadcast_to((box.lo + box.hi) / 2, kappa.shape), atol=1e-3)


def test_the_q_blend_is_applied_as_written():
    t = Tree(1)
    t.add_root()
    e = t.add_edges([0], [[0.0]], [3.0], [True], [False])
    t.set_prior(e, [10.0])
    assert t.edge_q[e[0]] == 10.0  # a new edge starts at Q_α
    t.backup([int(e[0])], 1.0, 1.0, "mean", blend=0.25)  # Q_MC = 3 + 1 = 4
    assert t.edge_mc[e[0]] == 4.0 and t.edge_q[e[0]] == pytest.approx(0.75 * 10.0 + 0.25 * 4.0)
    t.backup([int(e[0])], 3.0, 1.0, "mean", blend=0.25, schedule="visits")  # Q_MC = (4 + 6) / 2, n = 2
    q2 = 2 / (2 + 0.75 / 0.25)
    assert t.edge_q[e[0]] == pytest.approx((1 - q2) * 10.0 + q2 * 5.0)
    plain = Tree(1)
    plain.add_root()
    f = plain.add_edges([0], [[0.0]], [3.0], [True], [False])
    plain.backup([int(f[0])], 1.0, 1.0, "max", blend=0.25)  # no prior: Q is the Monte-Carlo value
    assert plain.edge_q[f[0]] == 4.0


def test_a_prior_sets_every_new_edges_q_in_the_search():
    problem = Tracking("griewank", 3, 3)

    class Constant:
        def value(self, states, depth, unit):
            return np.full(len(depth), 7.0)

    res = voot.search(problem, 30, seed=0, prior=Constant(), q_blend=0.5)
    n = res.tree.num_edges
    np.testing.assert_array_equal(res.tree.edge_prior[:n], 7.0)
    visited = res.tree.edge_visits[:n] > 0
    np.testing.assert_allclose(res.tree.edge_q[:n][visited], 0.5 * 7.0 + 0.5 * res.tree.edge_mc[:n][visited])


@pytest.mark.slow
def test_a_missing_or_mismatched_checkpoint_is_a_clear_error(tmp_path):
    small = Tracking("griewank", 3, 1)
    data = _known(small, 64, 0)
    ckpt = fit(
        TrainConfig("sampler", (8,), components=1, lr=1e-2, batch=32, epochs=2, patience=2, top=1.0),
        data,
        data,
        padded(small).used,
        1,
        progress=False,
    )
    save_checkpoint(tmp_path / "s.npz", ckpt)
    back = load_checkpoint(tmp_path / "s.npz", kind="sampler", features=3)
    for (w, b), (w2, b2) in zip(ckpt.params, back.params, strict=True):
        np.testing.assert_array_equal(w, w2)
        np.testing.assert_array_equal(b, b2)
    with pytest.raises(FileNotFoundError, match="gtamp train"):
        load_checkpoint(tmp_path / "none.npz")
    with pytest.raises(ValueError, match="horizon is 1, the problem needs 4"):
        Sampler(Tracking("griewank", 3, 4), str(tmp_path / "s.npz"))
    with pytest.raises(ValueError, match="kind is 'sampler', the problem needs 'q'"):
        QPrior(small, str(tmp_path / "s.npz"))


@pytest.mark.slow
def test_gtamp_train_writes_checkpoints_and_refuses_overlapping_instances(tmp_path, capsys):
    cfg = tmp_path / "t.toml"
    cfg.write_text(f"""
kind = "train"
name = "tiny"
output_dir = "{tmp_path}"
[problem]
domain = "tracking"
dim = 3
horizon = 2
[collect]
budget = 40
train_instances = [1, 2]
val_instances = [3]
[model]
hidden = [16]
epochs = 3
top = 1.0
""")
    assert cli.main(["train", str(cfg), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "| sampler |" in out and "| q |" in out
    assert (tmp_path / "tiny" / "sampler.npz").is_file() and (tmp_path / "tiny" / "q.npz").is_file()
    _, meta = dataset.load(tmp_path / "tiny" / "data.npz")
    assert meta["train_instances"] == [1, 2] and meta["val_instances"] == [3]
    assert (
        cli.main(
            ["train", str(cfg), 'collect.planner="sequence"', "collect.budget=200", 'name="tiny-sequence"', "--quiet"]
        )
        == 0
    )
    data, _ = dataset.load(tmp_path / "tiny-sequence" / "data.npz")
    assert len(data) == 3 * 200 and np.isfinite(data.q).all()  # every evaluation is an edge with a backed-up value
    assert cli.main(["train", str(cfg), 'collect.planner="sequence"', "collect.options={omega=2.0}"]) == 2
    assert "collect.options (sequence): sequence search: omega must be" in capsys.readouterr().err
    assert cli.main(["train", str(cfg), "collect.val_instances=[2]"]) == 2
    assert "must not overlap" in capsys.readouterr().err
    assert cli.main(["train", str(cfg), "model.lr=-1"]) == 2
    assert "model: lr must be > 0 and weight_decay >= 0" in capsys.readouterr().err


@pytest.mark.slow
def test_a_prior_serves_as_the_heuristic_of_sequence_search():
    from gtamp_jax import sequence_search
    from gtamp_jax.learning import heuristic

    problem = Tracking("griewank", 3, 3)

    class Smooth:
        def value(self, states, depth, unit):
            return 100.0 * (problem.horizon - np.asarray(depth)) - np.linalg.norm(unit - 0.5, axis=-1)

    h = heuristic(problem, Smooth(), samples=256)
    states = jax.tree.map(lambda a: np.repeat(np.asarray(a)[None], 3, 0), problem.init_state())
    values = h(states, np.array([0, 1, 3]))
    assert values[2] == 0.0 and values[0] > values[1] > 0  # more operators left, more to come
    asked = []

    def counted(states, depth):
        asked.append(len(depth))
        return h(states, depth)

    res = sequence_search.search(problem, 400, seed=0, heuristic=counted)
    blind = sequence_search.search(problem, 400, seed=0, heuristic=lambda states, depth: np.zeros(len(depth)))
    assert res.num_evaluations == 400 and np.isfinite(res.best_return)
    assert sum(asked) > 0  # the search ranked its prefixes by ĥ, which promises more operators to come:

    def last_depth(r) -> int:
        t = r.tree
        return int(np.sum(t.node_depth[t.edge_node[: t.num_edges]] == problem.horizon - 1))

    def two_steps_at(r) -> int:
        return int(np.flatnonzero(r.history > 150.0)[0])  # a return only two feasible steps reach

    # it spends more of its budget at the last depth and finds two-step plans sooner than with ĥ = 0
    assert last_depth(res) > 2 * last_depth(blind) and two_steps_at(res) < two_steps_at(blind)
    assert res.best_return >= blind.best_return
