"""gtamp-jax: batched, jit-compiled planners for the continuous parameters κ of task plans."""

from gtamp_jax import objectives, optimizers
from gtamp_jax.maximize import MaximizeResult, maximize, maximize_seeds
from gtamp_jax.spaces import Box
from gtamp_jax.voo import VOO, VOOState

__all__ = ["Box", "VOO", "VOOState", "MaximizeResult", "maximize", "maximize_seeds", "objectives", "optimizers"]
__version__ = "0.1.0"
