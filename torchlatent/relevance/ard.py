"""Gradient-based relevance of each ProMP weight for the reward: inverse ARD lengthscales.

A GP on the weights min-max scaled to [0, 1] (the unit cube BoTorch's priors are made for) with
the standardised reward as output and an SE-ARD kernel k(w, w') = exp(-sum_d (w_d - w'_d)^2 / (2 l_d^2))
is fitted by type-II maximum likelihood (BoTorch ``SingleTaskGP`` with its default,
dimension-scaled lengthscale prior). The expected squared gradient of its sample paths along w_d
is 1 / l_d^2, so

    relevance_d = 1 / l_d      (D,)

ranks the weights by how fast the reward changes along them, an alternative to M = MI(w_d; R)
for the column weights of :class:`torchlatent.relevance.weighting.MIWeighting`.
"""

from __future__ import annotations

import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms import Standardize
from gpytorch.mlls import ExactMarginalLogLikelihood

from torchlatent._checks import DTYPE, as_tensor
from torchlatent.runtime import seeded


def ard_relevance(W, R, seed: int = 0) -> torch.Tensor:
    """Inverse ARD lengthscales (D,) of a GP from the columns of W, scaled to [0, 1], to R.

    Args:
        W: (N, D) samples, e.g. ProMP weights of N demonstrations.
        R: (N,) rewards.
        seed: seed of the fit's random restarts.

    Returns:
        (D,) relevances 1 / l_d > 0 in units of 1 / (range of w_d); all zeros for constant rewards.

    Example:
        >>> relevance = ard_relevance(W, R)      # W (N, D), R (N,)
    """
    W = as_tensor(W, "W", ndim=2)
    R = as_tensor(R, "R", ndim=1)
    if R.shape[0] != W.shape[0]:
        raise ValueError(f"R has {R.shape[0]} entries but W has {W.shape[0]} rows")
    if W.shape[0] < 4:
        raise ValueError(f"W needs at least 4 samples to fit the relevance GP, got {W.shape[0]}")
    if R.max() == R.min():
        return torch.zeros(W.shape[1], dtype=DTYPE)
    low = W.min(0).values
    X = (W - low) / (W.max(0).values - low).clamp_min(1e-300)
    with seeded(seed):
        model = SingleTaskGP(X, R.unsqueeze(-1).to(DTYPE), outcome_transform=Standardize(m=1))
        fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
    return 1.0 / model.covar_module.lengthscale.detach().reshape(-1)
