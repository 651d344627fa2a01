"""MI-weighted GPLVM (paper Secs. II-C and III, Eqs. 4-6, 10, 15-17).

The centred weights Y (N, D) are scaled column-wise by f_d (``weighting``):
f_d = sqrt(M_d) ("sqrt", Eq. 15: the likelihood term of dimension d raised to the power M_d),
f_d = M_d ("linear", Eq. 17 as printed) or f_d = 1 ("none", the plain GPLVM), and by one global
scalar so that Y_MI has unit RMS. The latent points X (N, Q) are the MAP estimate of

    log p(Y_MI | X) + log N(X | 0, I) + log p(hyperparameters),
    log p(Y_MI | X) = sum_d log N(y_:,d | 0, K + sigma_noise^2 I)            (Eq. 10)

with one SE-ARD kernel K shared by all D outputs (Eq. 4), X initialised by PCA. Decoding a latent
point is the GP predictive mean (Eqs. 5-6) divided by f_d; a dimension with f_d = 0 carries no
information in Y_MI and is decoded to the demonstrations' mean.
"""

from __future__ import annotations

import math

import gpytorch
import torch
from gpytorch.constraints import GreaterThan, Interval
from gpytorch.priors import GammaPrior, NormalPrior

from ._checks import DTYPE, as_tensor, check_choice, check_positive_int
from .mi import mutual_information

WEIGHTINGS = ("sqrt", "linear", "none")


class MIGPLVM(gpytorch.Module):
    """GPLVM on MI-weighted ProMP weights, with MAP latent points.

    Args:
        latent_dim: Q, the latent dimension (paper: 4).
        weighting: ``"sqrt"`` (default, Eq. 15), ``"linear"`` (Eq. 17) or ``"none"`` (plain GPLVM).
        mi_floor: every M_d is raised to at least ``mi_floor * max(M)`` so that no weight is
            frozen at the demonstrations' mean by a noisy zero estimate; 0 disables the floor.
        mi_options: keyword arguments for :func:`torchlatent.mutual_information`.
        max_iter: L-BFGS iterations of the MAP fit.

    Example:
        >>> gplvm = MIGPLVM(latent_dim=4).fit(W, R)   # W (N, D), R (N,)
        >>> gplvm.latent.shape, gplvm.bounds.shape     # (N, 4), (2, 4)
        >>> W_hat = gplvm.decode(gplvm.latent)         # (N, D), = gplvm.reprojection()
    """

    def __init__(
        self,
        latent_dim: int = 4,
        weighting: str = "sqrt",
        mi_floor: float = 0.05,
        mi_options: dict | None = None,
        max_iter: int = 300,
    ):
        super().__init__()
        self.latent_dim = check_positive_int(latent_dim, "latent_dim")
        self.weighting = check_choice(weighting, "weighting", WEIGHTINGS)
        if not 0.0 <= mi_floor <= 1.0:
            raise ValueError(f"mi_floor must lie in [0, 1], got {mi_floor!r}")
        self.mi_floor = float(mi_floor)
        self.mi_options = dict(mi_options or {})
        self.max_iter = check_positive_int(max_iter, "max_iter")
        self.covar_module = gpytorch.kernels.ScaleKernel(
            gpytorch.kernels.RBFKernel(
                ard_num_dims=self.latent_dim,
                lengthscale_prior=GammaPrior(2.0, 2.0),
                lengthscale_constraint=GreaterThan(0.05),
            ),
            outputscale_prior=GammaPrior(2.0, 2.0),
        )
        self.likelihood = gpytorch.likelihoods.GaussianLikelihood(
            noise_constraint=Interval(1e-6, 1.0), noise_prior=GammaPrior(1.1, 20.0)
        )
        self.latent_prior = NormalPrior(0.0, 1.0)
        self.to(DTYPE)
        self.latent_param: torch.nn.Parameter | None = None

    # ------------------------------------------------------------------ fitting
    def fit(self, W, R) -> "MIGPLVM":
        """Estimate M = MI(W, R), weight the data and find the MAP latent points.

        Args:
            W: (N, D) ProMP weights of the demonstrations.
            R: (N,) their rewards.

        Raises:
            ValueError: bad shapes or values, N < latent_dim + 2, latent_dim > D, or every
                M_d = 0 (e.g. constant rewards) while ``weighting`` uses the MI.
        """
        W = as_tensor(W, "W", ndim=2)
        R = as_tensor(R, "R", ndim=1)
        n, d = W.shape
        if R.shape[0] != n:
            raise ValueError(f"R has {R.shape[0]} entries but W has {n} rows")
        if self.latent_dim > d:
            raise ValueError(f"latent_dim={self.latent_dim} exceeds the data dimension D={d} of W")
        if n < self.latent_dim + 2:
            raise ValueError(f"W needs at least latent_dim + 2 = {self.latent_dim + 2} rows, got {n}")
        self.mi = mutual_information(W, R, **self.mi_options)
        self.factors = self._factors(self.mi)
        self.data_mean = W.mean(0)
        weighted = (W - self.data_mean) * self.factors
        self.data_scale = weighted.pow(2).mean().sqrt().clamp_min(1e-300)
        self.train_targets = weighted / self.data_scale  # (N, D), unit RMS
        self.latent_param = torch.nn.Parameter(_pca(self.train_targets, self.latent_dim))
        self._initialise_hyperparameters()
        self._optimise()
        return self

    def _factors(self, mi: torch.Tensor) -> torch.Tensor:
        if self.weighting == "none":
            return torch.ones_like(mi)
        if mi.max() <= 0:
            raise ValueError(
                "R carries no information on any column of W (all mutual informations are 0, "
                "e.g. constant rewards); use weighting='none' or give varied rewards"
            )
        m = torch.maximum(mi, self.mi_floor * mi.max())
        return m.sqrt() if self.weighting == "sqrt" else m

    def _initialise_hyperparameters(self) -> None:
        self.covar_module.outputscale = 1.0
        self.covar_module.base_kernel.lengthscale = torch.ones(self.latent_dim, dtype=DTYPE)
        self.likelihood.noise = 1e-2

    def log_posterior(self) -> torch.Tensor:
        """Unnormalised log posterior of (X, hyperparameters), Eq. 10 plus the priors."""
        X, Y = self.latent_param, self.train_targets
        n, d = Y.shape
        K = self.covar_module(X).to_dense() + self.likelihood.noise * torch.eye(n, dtype=DTYPE)
        L = torch.linalg.cholesky(K)
        alpha = torch.cholesky_solve(Y, L)
        log_lik = -0.5 * (Y * alpha).sum() - d * L.diagonal().log().sum() - 0.5 * n * d * math.log(2 * math.pi)
        log_prior = self.latent_prior.log_prob(X).sum()
        for _, module, prior, closure, _ in self.named_priors():
            log_prior = log_prior + prior.log_prob(closure(module)).sum()
        return log_lik + log_prior

    def _optimise(self) -> None:
        self.train()
        params = [p for p in self.parameters() if p.requires_grad]
        optimiser = torch.optim.LBFGS(params, max_iter=self.max_iter, line_search_fn="strong_wolfe",
                                      tolerance_grad=1e-7, tolerance_change=1e-10)

        def closure():
            optimiser.zero_grad()
            loss = -self.log_posterior() / self.train_targets.numel()
            loss.backward()
            return loss

        optimiser.step(closure)
        self._cache_posterior()

    def _cache_posterior(self) -> None:
        """Cholesky factor and (K + sigma^2 I)^-1 Y of the fitted model, for Eq. 6."""
        self.eval()
        with torch.no_grad():
            X = self.latent_param
            K = self.covar_module(X).to_dense() + self.likelihood.noise * torch.eye(X.shape[0], dtype=DTYPE)
            self._chol = torch.linalg.cholesky(K)
            self._alpha = torch.cholesky_solve(self.train_targets, self._chol)

    FITTED_TENSORS = ("mi", "factors", "data_mean", "data_scale", "train_targets")

    def fitted_state(self) -> dict:
        """Everything needed to rebuild the fitted model with :meth:`from_fitted_state`."""
        self._require_fit()
        return {
            "init": {"latent_dim": self.latent_dim, "weighting": self.weighting, "mi_floor": self.mi_floor,
                     "mi_options": self.mi_options, "max_iter": self.max_iter},
            "tensors": {k: getattr(self, k) for k in self.FITTED_TENSORS},
            "parameters": self.state_dict(),
        }

    @classmethod
    def from_fitted_state(cls, state: dict) -> "MIGPLVM":
        """The fitted model saved by :meth:`fitted_state`."""
        model = cls(**state["init"])
        for key, value in state["tensors"].items():
            setattr(model, key, value)
        model.latent_param = torch.nn.Parameter(state["parameters"]["latent_param"].clone())
        model.load_state_dict(state["parameters"])
        model._cache_posterior()
        return model

    # ------------------------------------------------------------------ results
    @property
    def latent(self) -> torch.Tensor:
        """MAP latent points X: (N, Q)."""
        self._require_fit()
        return self.latent_param.detach()

    @property
    def bounds(self) -> torch.Tensor:
        """Omega_X, the smallest axis-aligned box holding the latent points: (2, Q)."""
        X = self.latent
        return torch.stack([X.min(0).values, X.max(0).values])

    def decode(self, X) -> torch.Tensor:
        """Predictive-mean weights of latent points (Eqs. 5-6), in the units of W.

        Args:
            X: (M, Q) latent points (or (Q,)).

        Returns:
            (M, D) weights (or (D,)).
        """
        self._require_fit()
        X = as_tensor(X, "X", ndim=(1, 2))
        single = X.dim() == 1
        X = X.unsqueeze(0) if single else X
        if X.shape[-1] != self.latent_dim:
            raise ValueError(f"X must have {self.latent_dim} columns, got shape {tuple(X.shape)}")
        with torch.no_grad():
            k_star = self.covar_module(X, self.latent_param).to_dense()  # (M, N)
            mean = k_star @ self._alpha * self.data_scale
            safe = torch.where(self.factors > 0, self.factors, torch.ones_like(self.factors))
            W_hat = torch.where(self.factors > 0, mean / safe, torch.zeros_like(mean)) + self.data_mean
        return W_hat[0] if single else W_hat

    def project(self, W, max_iter: int = 200) -> torch.Tensor:
        """Latent points of new data: argmin_x ||f(x) - y_MI||^2 + ||x||^2 / 2 per row.

        f is the GP predictive mean in the weighted space, so the fit favours the dimensions the
        weighting favours. Each row starts at the training latent point with the nearest data.

        Args:
            W: (M, D) weights in the units of the training data.

        Returns:
            (M, Q) latent points.
        """
        self._require_fit()
        W = as_tensor(W, "W", ndim=2)
        if W.shape[1] != self.train_targets.shape[1]:
            raise ValueError(f"W must have {self.train_targets.shape[1]} columns, got {W.shape[1]}")
        targets = (W - self.data_mean) * self.factors / self.data_scale
        nearest = torch.cdist(targets, self.train_targets).argmin(1)
        X = torch.nn.Parameter(self.latent[nearest].clone())
        optimiser = torch.optim.LBFGS([X], max_iter=max_iter, line_search_fn="strong_wolfe")
        noise = self.likelihood.noise.detach()

        def closure():
            optimiser.zero_grad()
            mean = self.covar_module(X, self.latent_param.detach()).to_dense() @ self._alpha
            loss = ((mean - targets) ** 2).sum() / (2 * noise) + 0.5 * (X**2).sum()
            loss.backward()
            return loss

        optimiser.step(closure)
        self.zero_grad(set_to_none=True)  # the kernel's hyperparameters are not being fitted here
        return X.detach()

    def reprojection(self) -> torch.Tensor:
        """decode(latent): the demonstrations' weights after encoding and decoding, (N, D)."""
        return self.decode(self.latent)

    def _require_fit(self) -> None:
        if self.latent_param is None:
            raise RuntimeError("MIGPLVM is not fitted: call fit(W, R) first")


def _pca(Y: torch.Tensor, q: int) -> torch.Tensor:
    """First q principal-component scores of Y (N, D), scaled so the first has unit variance."""
    centred = Y - Y.mean(0)
    U, S, _ = torch.linalg.svd(centred, full_matrices=False)
    scores = U[:, :q] * S[:q]
    # Fix each component's sign so that the result does not depend on the SVD backend.
    signs = torch.sign(scores[scores.abs().argmax(0), torch.arange(q)])
    scores = scores * signs
    return (scores / scores[:, 0].std().clamp_min(1e-300)).contiguous()
