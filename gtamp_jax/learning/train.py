"""Fitting π_θ and Q_α with optax, with held-out validation, early stopping and checkpoints.

The sampler learns from the feasible edges whose Q is in the top `top` fraction of their depth (the κ
the search found good); Q learns from every edge, infeasible ones included, on targets standardised
by the training set's mean and spread (kept in the checkpoint). Adam, or AdamW with `weight_decay`. Each epoch
is one jitted `lax.scan`
over shuffled minibatches; the parameters of the best validation loss are kept, and training stops
after `patience` epochs without improvement.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from gtamp_jax import fields
from gtamp_jax.learning import models
from gtamp_jax.learning.dataset import Dataset

__all__ = ["Checkpoint", "TrainConfig", "fit", "load_checkpoint", "save_checkpoint", "targets"]


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    kind: str = "sampler"  # "sampler" or "q"
    hidden: tuple[int, ...] = (128, 128)  # hidden layer widths
    components: int = 4  # mixture components of the sampler
    lr: float = 1e-3  # Adam(W) learning rate
    weight_decay: float = 0.0  # decoupled weight decay (AdamW) against overfitting few instances
    batch: int = 256  # minibatch size
    epochs: int = 300  # most training epochs
    patience: int = 30  # epochs without a better validation loss before training stops
    seed: int = 0  # initialisation and shuffling seed
    top: float = 0.25  # the sampler learns from the feasible edges in this top fraction of Q per depth

    def validate(self, prefix: str = "train") -> None:
        """Raises ValueError (a config error at the command line) naming the field under `prefix`."""
        fields.choice(prefix, self, "kind", ("sampler", "q"))
        fields.integer(prefix, self, ("components", "batch", "epochs", "patience"), 1)
        if not self.hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.hidden):
            raise ValueError(f"{prefix}: hidden must be a list of layer widths >= 1, got {list(self.hidden)!r}")
        if not self.lr > 0 or not self.weight_decay >= 0:
            raise ValueError(f"{prefix}: lr must be > 0 and weight_decay >= 0, got {self.lr!r}, {self.weight_decay!r}")
        if not 0 < self.top <= 1:
            raise ValueError(f"{prefix}: top must be in (0, 1], got {self.top!r}")


@dataclasses.dataclass
class Checkpoint:
    spec: models.Spec
    params: Any
    shift: float = 0.0  # Q targets' mean and spread: Q = shift + scale · output
    scale: float = 1.0
    meta: dict = dataclasses.field(default_factory=dict)  # train config, data config, losses

    def q(self, features: jax.Array, depth: jax.Array, kappa: jax.Array) -> jax.Array:
        return self.shift + self.scale * models.q_value(self.spec, self.params, features, depth, kappa)


def targets(cfg: TrainConfig, data: Dataset) -> Dataset:
    """The rows a model of `cfg.kind` learns from."""
    if cfg.kind == "q":
        return data
    keep = np.zeros(len(data), bool)
    for d in np.unique(data.depth):
        rows = np.flatnonzero((data.depth == d) & data.feasible)
        if len(rows):
            cut = np.quantile(data.q[rows], 1.0 - cfg.top)
            keep[rows[data.q[rows] >= cut]] = True
    return data.where(keep)


def _loss(spec: models.Spec, params, batch, shift, scale):
    feats, depth, kappa, q, mask = batch
    if spec.kind == "q":
        return jnp.mean((models.q_value(spec, params, feats, depth, kappa) - (q - shift) / scale) ** 2)
    return -jnp.mean(models.sampler_log_prob(spec, params, feats, depth, kappa, mask))


def fit(
    cfg: TrainConfig, train: Dataset, val: Dataset, used: np.ndarray, horizon: int, progress: bool = True
) -> Checkpoint:
    """Train a model of `cfg.kind` on `train`, early-stopped on `val`. `used [horizon, kd]`: the κ
    dimensions each depth's operator has (`gtamp_jax.problem.padded(problem).used`)."""
    cfg.validate()
    train, val = targets(cfg, train), targets(cfg, val)
    if len(train) == 0 or len(val) == 0:
        raise ValueError(
            f"train: no {'rows' if cfg.kind == 'q' else 'feasible rows'} to learn from "
            f"({len(train)} training, {len(val)} validation); collect more trees"
        )
    spec = models.Spec(
        cfg.kind, train.features.shape[1], horizon, train.kappa.shape[1], tuple(cfg.hidden), cfg.components
    )
    shift = float(np.mean(train.q)) if cfg.kind == "q" else 0.0
    scale = float(np.std(train.q) + 1e-6) if cfg.kind == "q" else 1.0

    def arrays(d):
        return (
            jnp.asarray(d.features),
            jnp.asarray(d.depth),
            jnp.asarray(d.kappa),
            jnp.asarray(d.q),
            jnp.asarray(used[d.depth]),
        )

    tr, va = arrays(train), arrays(val)
    key = jax.random.key(cfg.seed)
    key, k_init = jax.random.split(key)
    params = models.init(k_init, spec)
    opt = optax.adamw(cfg.lr, weight_decay=cfg.weight_decay) if cfg.weight_decay else optax.adam(cfg.lr)
    state = opt.init(params)
    batch = min(cfg.batch, len(train))
    steps = len(train) // batch

    @jax.jit
    def epoch(params, state, key):
        order = jax.random.permutation(key, len(train))[: steps * batch].reshape(steps, batch)

        def one(carry, rows):
            p, s = carry
            loss, grads = jax.value_and_grad(
                lambda p: _loss(spec, p, jax.tree.map(lambda a: a[rows], tr), shift, scale)
            )(p)
            updates, s = opt.update(grads, s, p)
            return (optax.apply_updates(p, updates), s), loss

        (params, state), losses = jax.lax.scan(one, (params, state), order)
        return params, state, jnp.mean(losses)

    val_loss = jax.jit(lambda p: _loss(spec, p, va, shift, scale))
    best, best_params, best_epoch, history = np.inf, params, 0, {"train": [], "val": []}
    bar = tqdm(range(cfg.epochs), desc=f"train {cfg.kind}", unit="epoch", disable=not progress, leave=False)
    for e in bar:
        key, k = jax.random.split(key)
        params, state, loss = epoch(params, state, k)
        v = float(val_loss(params))
        history["train"].append(float(loss))
        history["val"].append(v)
        if v < best:
            best, best_params, best_epoch = v, params, e
        bar.set_postfix(train=f"{float(loss):.4g}", val=f"{v:.4g}")
        if e - best_epoch >= cfg.patience:
            break
    meta = {
        "train": dataclasses.asdict(cfg),
        "best_epoch": best_epoch,
        "best_val": best,
        "initial_val": history["val"][0],
        "history": history,
        "rows": [len(train), len(val)],
    }
    return Checkpoint(spec, best_params, shift, scale, meta)


def save_checkpoint(path: str | Path, ckpt: Checkpoint) -> None:
    """Parameters as arrays plus the model spec and metadata as JSON, written through a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {f"w{i}": np.asarray(w) for i, (w, _) in enumerate(ckpt.params)}
    arrays |= {f"b{i}": np.asarray(b) for i, (_, b) in enumerate(ckpt.params)}
    head = {
        "spec": ckpt.spec._asdict(),
        "shift": ckpt.shift,
        "scale": ckpt.scale,
        "meta": ckpt.meta,
        "format": "gtamp-jax/1",
    }
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, header=np.asarray(json.dumps(head)), **arrays)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def load_checkpoint(path: str | Path, **expect) -> Checkpoint:
    """The checkpoint at `path`; `expect` (kind, features, horizon, kappa_dim) must match its model spec."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist; train one with `gtamp train CONFIG`")
    with np.load(path) as f:
        if "header" not in f.files:
            raise ValueError(f"checkpoint {str(path)!r} is not a gtamp-jax checkpoint (no header)")
        head = json.loads(str(f["header"]))
        n = len([k for k in f.files if k.startswith("w")])
        params = [(jnp.asarray(f[f"w{i}"]), jnp.asarray(f[f"b{i}"])) for i in range(n)]
    raw = head["spec"]
    spec = models.Spec(
        raw["kind"], raw["features"], raw["horizon"], raw["kappa_dim"], tuple(raw["hidden"]), raw["components"]
    )
    for name, want in expect.items():
        have = getattr(spec, name)
        if want is not None and have != want:
            raise ValueError(
                f"checkpoint {str(path)!r}: {name} is {have!r}, the problem needs {want!r}; "
                "train a model on this problem's data"
            )
    return Checkpoint(spec, params, head["shift"], head["scale"], head["meta"])
