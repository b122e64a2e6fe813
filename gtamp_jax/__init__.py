"""gtamp-jax: batched, jit-compiled planners for the continuous parameters κ of task plans."""
from gtamp_jax import objectives, optimizers
from gtamp_jax.maximize import MaximizeResult, maximize
from gtamp_jax.spaces import Box
from gtamp_jax.voo import VOO, VOOState

__all__ = ["Box", "VOO", "VOOState", "MaximizeResult", "maximize", "objectives", "optimizers"]
__version__ = "0.1.0"
