"""GPLVM with MAP latent points, and its MI-weighted use on ProMP weights (paper Secs. II-C, III).

:class:`GPLVM` models targets Y (N, D) with latent points X (N, Q), the MAP estimate of

    log p(Y | X) + log N(X | 0, I) + log p(hyperparameters),
    log p(Y | X) = sum_d c_d log N(y_:,d | 0, K + sigma_noise^2 I)        (Eq. 10; c_d = 1 there)

with one SE-ARD kernel K shared by all D outputs (Eq. 4), X initialised by PCA and held in a
gpytorch ``MAPLatentVariable`` with its registered N(0, I) prior. Its predictive mean at new
latent points is Eqs. 5-6. :class:`MIGPLVM` fits it to the MI-weighted weights
Y_MI = :class:`torchlatent.relevance.weighting.MIWeighting` (W) and decodes back through the inverse weighting.
"""

from __future__ import annotations

import math

import gpytorch
import torch
from gpytorch.constraints import GreaterThan, Interval
from gpytorch.models.gplvm import MAPLatentVariable
from gpytorch.priors import GammaPrior, NormalPrior

from torchlatent._checks import DTYPE, as_tensor, check_positive_int
from torchlatent.relevance.weighting import WEIGHTINGS, MIWeighting

__all__ = ["GPLVM", "MIGPLVM", "WEIGHTINGS"]


class GPLVM(gpytorch.Module):
    """Exact GPLVM: SE-ARD kernel, Gaussian noise, MAP latent points with a N(0, I) prior.

    Args:
        latent_dim: Q, the latent dimension (paper: 4).
        max_iter: L-BFGS iterations of the MAP fit.

    Example:
        >>> gplvm = GPLVM(latent_dim=4).fit(Y)        # Y (N, D)
        >>> gplvm.latent.shape                         # (N, 4)
        >>> Y_hat = gplvm.predict(gplvm.latent)        # (N, D), Eq. 6
    """

    def __init__(self, latent_dim: int = 4, max_iter: int = 300):
        super().__init__()
        self.latent_dim = check_positive_int(latent_dim, "latent_dim")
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
        self.to(DTYPE)
        self.latent_variable: MAPLatentVariable | None = None
        self.point_weights: torch.Tensor | None = None  # (N,) in (0, 1]; None: every point alike
        self.column_weights: torch.Tensor | None = None  # (D,) >= 0; None: every output alike

    def fit(self, Y, column_weights=None) -> "GPLVM":
        """Find the MAP latent points and hyperparameters for targets Y (N, D).

        ``column_weights`` c (D,) >= 0 raise output d's likelihood term to the power c_d (Eq. 10),
        e.g. a supervised GPLVM's reward column weighted against the D - 1 others (None: all 1).
        """
        Y = as_tensor(Y, "Y", ndim=2)
        n, d = Y.shape
        if column_weights is not None:
            column_weights = as_tensor(column_weights, "column_weights", ndim=1)
            if column_weights.shape[0] != d or (column_weights < 0).any() or not (column_weights > 0).any():
                raise ValueError(f"column_weights must be ({d},) values >= 0, not all 0")
        self.column_weights = column_weights
        if self.latent_dim > d:
            raise ValueError(f"latent_dim={self.latent_dim} exceeds the data dimension D={d} of W")
        if n < self.latent_dim + 2:
            raise ValueError(f"W needs at least latent_dim + 2 = {self.latent_dim + 2} rows, got {n}")
        self.train_targets = Y
        self._set_latent(_pca(Y, self.latent_dim))
        self.covar_module.outputscale = 1.0
        self.covar_module.base_kernel.lengthscale = torch.ones(self.latent_dim, dtype=DTYPE)
        self.likelihood.noise = 1e-2
        self._optimise()
        return self

    def refit(self, Y, X_init, point_weights=None, max_iter: int = 50) -> "GPLVM":
        """Warm-started MAP fit to new targets Y (M, D) from latent points X_init (M, Q), starting
        at the current hyperparameters, with ``max_iter`` L-BFGS iterations.

        ``point_weights`` (M,) in (0, 1] raise row i's likelihood term to the power w_i: its noise
        variance becomes sigma_noise^2 / w_i in K + diag(sigma_noise^2 / w) (Eq. 10), so that
        low-weight rows shape the fit less (None: all rows alike).
        """
        self._require_fit()
        Y = as_tensor(Y, "Y", ndim=2)
        X_init = as_tensor(X_init, "X_init", ndim=2)
        if Y.shape[1] != self.train_targets.shape[1]:
            raise ValueError(f"Y must have {self.train_targets.shape[1]} columns, got {Y.shape[1]}")
        if X_init.shape != (Y.shape[0], self.latent_dim):
            raise ValueError(f"X_init must have shape ({Y.shape[0]}, {self.latent_dim}), got {tuple(X_init.shape)}")
        if point_weights is not None:
            point_weights = as_tensor(point_weights, "point_weights", ndim=1)
            if point_weights.shape[0] != Y.shape[0] or not ((point_weights > 0) & (point_weights <= 1)).all():
                raise ValueError(f"point_weights must be ({Y.shape[0]},) values in (0, 1]")
        self.train_targets, self.point_weights = Y, point_weights
        self._set_latent(X_init.clone())
        max_iter, self.max_iter = self.max_iter, check_positive_int(max_iter, "max_iter")
        try:
            self._optimise()
        finally:
            self.max_iter = max_iter
        return self

    def _noise(self, n: int) -> torch.Tensor:
        """The (n, n) noise term of Eq. 10: sigma_noise^2 I, or diag(sigma_noise^2 / w)."""
        if self.point_weights is None:
            return self.likelihood.noise * torch.eye(n, dtype=DTYPE)
        return torch.diag(self.likelihood.noise / self.point_weights)

    def _set_latent(self, X: torch.Tensor) -> None:
        self.latent_variable = MAPLatentVariable(X.shape[0], self.latent_dim, torch.nn.Parameter(X),
                                                 NormalPrior(0.0, 1.0))

    def log_posterior(self) -> torch.Tensor:
        """Unnormalised log posterior of (X, hyperparameters): Eq. 10 plus the registered priors."""
        X, Y = self.latent_variable.X, self.train_targets
        n, d = Y.shape
        K = self.covar_module(X).to_dense() + self._noise(n)
        L = torch.linalg.cholesky(K)
        alpha = torch.cholesky_solve(Y, L)
        if self.column_weights is None:
            log_lik = -0.5 * (Y * alpha).sum() - d * L.diagonal().log().sum() - 0.5 * n * d * math.log(2 * math.pi)
        else:
            c = self.column_weights
            log_lik = (-0.5 * (c * (Y * alpha).sum(0)).sum() - c.sum() * L.diagonal().log().sum()
                       - 0.5 * n * c.sum() * math.log(2 * math.pi))
        # The latent prior first, then the hyperparameter priors: a fixed order of summation.
        priors = sorted(self.named_priors(), key=lambda item: not item[0].startswith("latent_variable"))
        return log_lik + sum(prior.log_prob(closure(module)).sum() for _, module, prior, closure, _ in priors)

    def _optimise(self) -> None:
        self.train()
        latent = self.latent_variable.X
        params = [latent] + [p for name, p in self.named_parameters()
                             if p.requires_grad and not name.startswith("latent_variable")]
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
            X = self.latent_variable.X
            K = self.covar_module(X).to_dense() + self._noise(X.shape[0])
            self._chol = torch.linalg.cholesky(K)
            self._alpha = torch.cholesky_solve(self.train_targets, self._chol)

    @property
    def latent(self) -> torch.Tensor:
        """MAP latent points X: (N, Q)."""
        self._require_fit()
        return self.latent_variable.X.detach()

    def predict(self, X) -> torch.Tensor:
        """Predictive mean k(X, X_train) (K + sigma^2 I)^-1 Y of latent points (M, Q): (M, D)."""
        with torch.no_grad():
            return self.covar_module(X, self.latent_variable.X).to_dense() @ self._alpha

    def project(self, Y, max_iter: int = 200, column_weights=None) -> torch.Tensor:
        """Latent points of new targets: argmin_x sum_d c_d (predict(x) - y)_d^2 / (2 sigma^2) + ||x||^2 / 2
        per row.

        Each row starts at the training latent point with the nearest target (in the same c-weighted norm).

        Args:
            Y: (M, D) targets in the units of the training targets.
            column_weights: c (D,) >= 0, e.g. 0 for an output unknown for the new rows (None: all 1).

        Returns:
            (M, Q) latent points.
        """
        c = torch.ones(Y.shape[1], dtype=DTYPE) if column_weights is None else column_weights
        root = c.sqrt()
        nearest = torch.cdist(Y * root, self.train_targets * root).argmin(1)
        X = torch.nn.Parameter(self.latent[nearest].clone())
        optimiser = torch.optim.LBFGS([X], max_iter=max_iter, line_search_fn="strong_wolfe")
        noise = self.likelihood.noise.detach()
        train_X = self.latent_variable.X.detach()

        def closure():
            optimiser.zero_grad()
            mean = self.covar_module(X, train_X).to_dense() @ self._alpha
            loss = (c * (mean - Y) ** 2).sum() / (2 * noise) + 0.5 * (X**2).sum()
            loss.backward()
            return loss

        optimiser.step(closure)
        self.zero_grad(set_to_none=True)  # the kernel's hyperparameters are not being fitted here
        return X.detach()

    def state(self) -> dict:
        """Settings, targets and fitted parameters; :meth:`from_state` rebuilds the same model.

        Named apart from ``state_dict``: on a torch Module that stays torch's (the parameters alone),
        which gpytorch and BoTorch rely on; the owning model's ``state_dict`` holds this one.
        """
        self._require_fit()
        state = {"latent_dim": self.latent_dim, "max_iter": self.max_iter, "train_targets": self.train_targets,
                 "parameters": self.state_dict()}
        if self.point_weights is not None:
            state["point_weights"] = self.point_weights
        if self.column_weights is not None:
            state["column_weights"] = self.column_weights
        return state

    @classmethod
    def from_state(cls, state: dict) -> "GPLVM":
        """The fitted model saved by :meth:`state`."""
        model = cls(state["latent_dim"], state["max_iter"])
        model.train_targets = state["train_targets"]
        model.point_weights = state.get("point_weights")
        model.column_weights = state.get("column_weights")
        model._set_latent(state["parameters"]["latent_variable.X"].clone())
        model.load_state_dict(state["parameters"])
        model._cache_posterior()
        return model

    def _require_fit(self) -> None:
        if self.latent_variable is None:
            raise RuntimeError("the GPLVM is not fitted: call fit first")


class LatentBox:
    """The latent points of a fitted model's GPLVM ``self.gp`` and the box that holds them."""

    @property
    def latent(self) -> torch.Tensor:
        """MAP latent points X: (N, Q)."""
        self._require_fit()
        return self.gp.latent

    @property
    def bounds(self) -> torch.Tensor:
        """Omega_X, the smallest axis-aligned box holding the latent points: (2, Q)."""
        X = self.latent
        return torch.stack([X.min(0).values, X.max(0).values])


class MIGPLVM(LatentBox):
    """GPLVM on MI-weighted ProMP weights (Eqs. 15-17): fit, latent box, decoding, projection.

    Args:
        latent_dim: Q, the latent dimension (paper: 4).
        weighting: ``"sqrt"`` (default, Eq. 15), ``"linear"`` (Eq. 17), ``"square"`` or ``"none"``
            (plain GPLVM).
        mi_floor, mi_options, relevance, normalisation: of :class:`torchlatent.relevance.weighting.MIWeighting`.
        max_iter: L-BFGS iterations of the MAP fit.

    Example:
        >>> gplvm = MIGPLVM(latent_dim=4).fit(W, R)   # W (N, D), R (N,)
        >>> gplvm.latent.shape, gplvm.bounds.shape     # (N, 4), (2, 4)
        >>> W_hat = gplvm.decode(gplvm.latent)         # (N, D), = gplvm.reprojection()
    """

    def __init__(self, latent_dim: int = 4, weighting: str = "sqrt", mi_floor: float = 0.05,
                 mi_options: dict | None = None, max_iter: int = 300, relevance: str = "mi",
                 normalisation: str = "global"):
        self.transform = MIWeighting(weighting, mi_floor, mi_options, relevance, normalisation)
        self.gp = GPLVM(latent_dim, max_iter)
        self.latent_dim = self.gp.latent_dim
        self.weighting = weighting
        self._fitted = False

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
        if R.shape[0] != W.shape[0]:
            raise ValueError(f"R has {R.shape[0]} entries but W has {W.shape[0]} rows")
        if self.latent_dim > W.shape[1]:
            raise ValueError(f"latent_dim={self.latent_dim} exceeds the data dimension D={W.shape[1]} of W")
        if W.shape[0] < self.latent_dim + 2:
            raise ValueError(f"W needs at least latent_dim + 2 = {self.latent_dim + 2} rows, got {W.shape[0]}")
        self.gp.fit(self.transform.fit(W, R).transform(W))
        self._fitted = True
        return self

    def refit(self, W, R, X_init, point_weights=None, max_iter: int = 50) -> "MIGPLVM":
        """Re-estimate the MI weighting on (W, R) and refit the GPLVM warm-started
        (:meth:`GPLVM.refit`): latent points from X_init (M, Q), the current hyperparameters.

        Args:
            W: (M, D) weights, e.g. the demonstrations and the executed rollouts; R: (M,) rewards.
            X_init: (M, Q) starting latent points (e.g. the current latent points of the rows
                fitted before and :meth:`project` of the new ones).
            point_weights: (M,) in (0, 1], each row's likelihood power (None: all alike).
        """
        self._require_fit()
        W = as_tensor(W, "W", ndim=2)
        R = as_tensor(R, "R", ndim=1)
        if R.shape[0] != W.shape[0]:
            raise ValueError(f"R has {R.shape[0]} entries but W has {W.shape[0]} rows")
        self.gp.refit(self.transform.fit(W, R).transform(W), X_init, point_weights, max_iter)
        return self

    @property
    def mi(self) -> torch.Tensor:
        """(D,) mutual information of each weight with the reward."""
        return self.transform.mi

    @property
    def factors(self) -> torch.Tensor:
        """(D,) the column weights f of Y_MI."""
        return self.transform.factors

    def decode(self, X) -> torch.Tensor:
        """Predictive-mean weights of latent points (Eqs. 5-6), in the units of W.

        Args:
            X: (M, Q) latent points (or (Q,)).

        Returns:
            (M, D) weights (or (D,)); dimensions with f_d = 0 at the demonstrations' mean.
        """
        self._require_fit()
        X = as_tensor(X, "X", ndim=(1, 2))
        single = X.dim() == 1
        X = X.unsqueeze(0) if single else X
        if X.shape[-1] != self.latent_dim:
            raise ValueError(f"X must have {self.latent_dim} columns, got shape {tuple(X.shape)}")
        W_hat = self.transform.untransform(self.gp.predict(X))
        return W_hat[0] if single else W_hat

    def project(self, W, max_iter: int = 200) -> torch.Tensor:
        """Latent points (M, Q) of new weights W (M, D), fitted in the weighted space
        (:meth:`GPLVM.project`), so the fit favours the dimensions the weighting favours."""
        self._require_fit()
        W = as_tensor(W, "W", ndim=2)
        if W.shape[1] != self.gp.train_targets.shape[1]:
            raise ValueError(f"W must have {self.gp.train_targets.shape[1]} columns, got {W.shape[1]}")
        return self.gp.project(self.transform.transform(W), max_iter)

    def reprojection(self) -> torch.Tensor:
        """decode(latent): the demonstrations' weights after encoding and decoding, (N, D)."""
        return self.decode(self.latent)

    def state_dict(self) -> dict:
        """Everything needed to rebuild the fitted model with :meth:`from_state_dict`."""
        self._require_fit()
        return {"weighting": self.transform.state_dict(), "gplvm": self.gp.state()}

    @classmethod
    def from_state_dict(cls, state: dict) -> "MIGPLVM":
        """The fitted model saved by :meth:`state_dict`."""
        transform = MIWeighting.from_state_dict(state["weighting"])
        gp = GPLVM.from_state(state["gplvm"])
        model = cls(gp.latent_dim, transform.weighting, transform.mi_floor, transform.mi_options, gp.max_iter,
                    transform.relevance, transform.normalisation)
        model.transform, model.gp, model._fitted = transform, gp, True
        return model

    def _require_fit(self) -> None:
        if not self._fitted:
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
