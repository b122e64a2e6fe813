"""Learning from planning experience: datasets from search trees, a mixture-density sampler and a
Q model in JAX, trained with optax, and their use as VOOT's proposal guide and value prior."""

from gtamp_jax.learning import dataset, guides, models, train
from gtamp_jax.learning.dataset import Dataset
from gtamp_jax.learning.guides import QPrior, Sampler, heuristic
from gtamp_jax.learning.train import Checkpoint, TrainConfig, fit, load_checkpoint, save_checkpoint

__all__ = [
    "Checkpoint",
    "Dataset",
    "QPrior",
    "Sampler",
    "TrainConfig",
    "dataset",
    "fit",
    "guides",
    "heuristic",
    "load_checkpoint",
    "models",
    "save_checkpoint",
    "train",
]
