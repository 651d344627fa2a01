"""Methods torchlatent is compared against, on the same ProMP weights and tasks."""

from .bo_full import run_bo_full
from .cmaes import run_cmaes
from .reps import reps_update, run_reps

__all__ = ["reps_update", "run_bo_full", "run_cmaes", "run_reps"]
