"""Supervised GPLVM: the reward as one more observed output of the GPLVM, with a weight.

The GPLVM of :mod:`torchlatent.models.gplvm` is fitted to the targets [Y, y_R] (N, D + 1): Y = the
weighted ProMP weights (:class:`torchlatent.relevance.weighting.MIWeighting`, plain by default) and y_R
the standardised reward target (R itself, or the paper's plotted score -log10(-R)), with the
reward column's likelihood term raised to the power lambda (``reward_weight``):

    log p(Y, y_R | X) = sum_d log N(y_:,d | 0, K + sigma^2 I) + lambda log N(y_R | 0, K + sigma^2 I)

so that latent points of demos with similar rewards are pulled together. Decoding uses the D
weight outputs only; new weights (with unknown reward) are projected on the D weight outputs.
"""

from __future__ import annotations

import math

import torch

from torchlatent._checks import DTYPE, as_tensor, check_choice
from torchlatent.models.gplvm import GPLVM, LatentBox
from torchlatent.relevance.weighting import MIWeighting

REWARD_TARGETS = ("reward", "score")


class SupervisedGPLVM(LatentBox):
    """GPLVM on ProMP weights and their reward (module docstring): fit, latent box, decoding, projection.

    Args:
        latent_dim: Q, the latent dimension (paper: 4).
        reward_weight: lambda > 0, the power of the reward column's likelihood term.
        reward_target: ``"score"`` (-log10(-R), default; needs R < 0) or ``"reward"`` (R).
        weighting, mi_floor, mi_options: of :class:`torchlatent.relevance.weighting.MIWeighting` for the
            weight columns (default ``"none"``: plain weights).
        max_iter: L-BFGS iterations of the MAP fit.

    Example:
        >>> gplvm = SupervisedGPLVM(latent_dim=4, reward_weight=10.0).fit(W, R)   # W (N, D), R (N,)
        >>> W_hat = gplvm.decode(gplvm.latent)                                   # (N, D)
        >>> X_new = gplvm.project(W_new)                                         # (M, 4)
    """

    def __init__(self, latent_dim: int = 4, reward_weight: float = 1.0, reward_target: str = "score",
                 weighting: str = "none", mi_floor: float = 0.05, mi_options: dict | None = None,
                 max_iter: int = 300):
        if not (isinstance(reward_weight, (int, float)) and math.isfinite(reward_weight) and reward_weight > 0):
            raise ValueError(f"reward_weight must be a positive number, got {reward_weight!r}")
        self.reward_weight = float(reward_weight)
        self.reward_target = check_choice(reward_target, "reward_target", REWARD_TARGETS)
        self.transform = MIWeighting(weighting, mi_floor, mi_options)
        self.gp = GPLVM(latent_dim, max_iter)
        self.latent_dim = self.gp.latent_dim
        self._fitted = False

    def targets(self, W: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
        """[weighted W, standardised reward target] (N, D + 1) of weights (N, D) and rewards (N,)."""
        target = R if self.reward_target == "reward" else -torch.log10(-R)
        standardised = (target - self._offset) / self._spread
        return torch.cat([self.transform.transform(W), standardised[:, None]], 1)

    def fit(self, W, R) -> "SupervisedGPLVM":
        """Weight W, standardise the reward target and find the MAP latent points.

        Args:
            W: (N, D) ProMP weights of the demonstrations.
            R: (N,) their rewards (all < 0 for ``reward_target="score"``).

        Raises:
            ValueError: bad shapes or values, N < latent_dim + 2, latent_dim > D, constant rewards,
                or a reward >= 0 with ``reward_target="score"``.
        """
        W = as_tensor(W, "W", ndim=2)
        R = as_tensor(R, "R", ndim=1)
        if R.shape[0] != W.shape[0]:
            raise ValueError(f"R has {R.shape[0]} entries but W has {W.shape[0]} rows")
        if self.reward_target == "score" and (R >= 0).any():
            raise ValueError("R must be < 0 everywhere for reward_target='score' (-log10(-R)); use 'reward'")
        if R.max() == R.min():
            raise ValueError("R is constant: a supervised GPLVM needs varied rewards")
        target = R if self.reward_target == "reward" else -torch.log10(-R)
        self._offset, self._spread = target.mean(), target.std()
        self.transform.fit(W, R)
        column_weights = torch.ones(W.shape[1] + 1, dtype=DTYPE)
        column_weights[-1] = self.reward_weight
        self.gp.fit(self.targets(W, R), column_weights)
        self._fitted = True
        return self

    def decode(self, X) -> torch.Tensor:
        """Predictive-mean weights (M, D) of latent points X (M, Q) (Eqs. 5-6), in the units of W."""
        self._require_fit()
        X = as_tensor(X, "X", ndim=2)
        if X.shape[-1] != self.latent_dim:
            raise ValueError(f"X must have {self.latent_dim} columns, got shape {tuple(X.shape)}")
        return self.transform.untransform(self.gp.predict(X)[:, :-1])

    def project(self, W, max_iter: int = 200) -> torch.Tensor:
        """Latent points (M, Q) of new weights W (M, D), fitted on the D weight outputs only."""
        self._require_fit()
        W = as_tensor(W, "W", ndim=2)
        n_weights = self.gp.train_targets.shape[1] - 1
        if W.shape[1] != n_weights:
            raise ValueError(f"W must have {n_weights} columns, got {W.shape[1]}")
        Y = torch.cat([self.transform.transform(W), torch.zeros(W.shape[0], 1, dtype=DTYPE)], 1)
        mask = torch.ones(n_weights + 1, dtype=DTYPE)
        mask[-1] = 0.0
        return self.gp.project(Y, max_iter, column_weights=mask)

    def _require_fit(self) -> None:
        if not self._fitted:
            raise RuntimeError("SupervisedGPLVM is not fitted: call fit(W, R) first")
