"""Bayesian optimisation over a search box: the surrogate and acquisition, its contextual form, trust regions."""

from torchlatent.bo.contextual import ContextualOptimizer
from torchlatent.bo.optimizer import BayesianOptimizer
from torchlatent.bo.trust_region import TrustRegion


def optimizer_from_state_dict(state: dict) -> BayesianOptimizer:
    """The optimiser (plain or contextual) saved by its ``state_dict()``."""
    cls = ContextualOptimizer if "train_C" in state else BayesianOptimizer
    return cls.from_state_dict(state)


__all__ = ["BayesianOptimizer", "ContextualOptimizer", "TrustRegion", "optimizer_from_state_dict"]
