"""ProMP + MI-GPLVM fitted to demonstrations: latent points <-> trajectories (Alg. 1, steps 1-5)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchlatent.models.gplvm import MIGPLVM
from torchlatent.primitives.demos import DemoSet
from torchlatent.primitives.promp import ProMP


@dataclass
class LatentModel:
    """ProMP + MI-GPLVM fitted to demonstrations.

    Attributes:
        promp: the fitted ProMP.
        gplvm: the fitted MIGPLVM.
        weights: (N, D) ProMP weights of the demonstrations.
        n_steps: time steps of decoded trajectories.
    """

    promp: ProMP
    gplvm: MIGPLVM
    weights: torch.Tensor
    n_steps: int

    def decode(self, X) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent points (M, Q) -> weights (M, D) and trajectories (M, n_steps, r)."""
        weights = self.gplvm.decode(X)
        return weights, self.promp.trajectory(weights, self.n_steps)


def fit_latent_model(demos, rewards, latent_dim: int = 4, weighting: str = "sqrt", n_basis: int = 11,
                     **gplvm_options) -> LatentModel:
    """Steps 1-5 of Algorithm 1: ProMP weights, their MI with the rewards, the MI-GPLVM.

    Args:
        demos: (N, T, r) demonstrations (or a sequence of (T_n, r)).
        rewards: (N,) their rewards.
        gplvm_options: further :class:`MIGPLVM` arguments (``mi_floor``, ``mi_options``, ...).
    """
    data = DemoSet(demos, rewards, n_basis)
    gplvm = MIGPLVM(latent_dim=latent_dim, weighting=weighting, **gplvm_options).fit(data.weights, data.rewards)
    return LatentModel(data.promp, gplvm, data.weights, data.n_steps)
