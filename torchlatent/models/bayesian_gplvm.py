"""Bayesian GPLVM: variational latent points instead of MAP ones (Titsias & Lawrence 2010).

q(X) = prod_n N(x_n | mu_n, diag(s_n^2)) (gpytorch's ``VariationalLatentVariable``) and M
inducing points per output with q(u) (gpytorch's ``BayesianGPLVM`` with a ``VariationalStrategy``)
give the evidence lower bound

    L = sum_n w_n E_q(X) q(f)[log N(y_n | f_n, sigma^2 I)] - KL(q(u) || p(u)) - KL(q(X) || N(0, I)),

maximised with Adam on one reparameterised sample of X per step (the stochastic form of
Titsias & Lawrence's bound; their psi-statistics integrate X analytically). The bound factorises
over rows given u, so the row weights w_n (1 by default; rank weights in refits) weight each row's
expected log likelihood as Tripp et al. (2020) weight a loss. The latent points are the means
mu; decoding is the predictive mean of f. :class:`BayesianMIGPLVM` is :class:`MIGPLVM` with it.
"""

from __future__ import annotations

import gpytorch
import torch
from gpytorch.constraints import GreaterThan, Interval
from gpytorch.models.gplvm import BayesianGPLVM, VariationalLatentVariable
from gpytorch.priors import NormalPrior
from gpytorch.variational import CholeskyVariationalDistribution, VariationalStrategy

from torchlatent._checks import DTYPE, as_tensor, check_positive_int
from torchlatent.models.gplvm import MIGPLVM, _pca
from torchlatent.relevance.weighting import MIWeighting


class _Model(BayesianGPLVM):
    """SE-ARD kernel shared by the D outputs, M inducing points per output, q(X) Gaussian."""

    def __init__(self, X_init: torch.Tensor, data_dim: int, n_inducing: int):
        n, q = X_init.shape
        inducing = X_init[torch.linspace(0, n - 1, n_inducing).round().long()].expand(data_dim, -1, -1).clone()
        q_u = CholeskyVariationalDistribution(n_inducing, batch_shape=torch.Size([data_dim]))
        strategy = VariationalStrategy(self, inducing, q_u, learn_inducing_locations=True)
        prior = NormalPrior(torch.zeros(n, q, dtype=DTYPE), torch.ones(n, q, dtype=DTYPE))
        latent = VariationalLatentVariable(n, data_dim, q, torch.nn.Parameter(X_init.clone()), prior)
        super().__init__(latent, strategy)
        latent.q_log_sigma = torch.nn.Parameter(torch.full((n, q), -2.0, dtype=DTYPE))  # s = softplus(-2) ~ 0.13
        self.mean_module = gpytorch.means.ZeroMean()
        self.covar_module = gpytorch.kernels.ScaleKernel(
            gpytorch.kernels.RBFKernel(ard_num_dims=q, lengthscale_constraint=GreaterThan(0.05)))

    def forward(self, X):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(X), self.covar_module(X))


class VariationalGPLVM(gpytorch.Module):
    """The variational GPLVM fit with the interface of :class:`torchlatent.models.gplvm.GPLVM`.

    Args:
        latent_dim: Q.
        max_iter: Adam steps of a fit (a refit takes its own ``max_iter``).
        n_inducing: M inducing points per output (at most N).
        seed: seed of the latent samples.

    Example:
        >>> gp = VariationalGPLVM(latent_dim=4).fit(Y)     # Y (N, D)
        >>> gp.latent.shape, gp.predict(gp.latent).shape  # (N, 4), (N, D)
    """

    def __init__(self, latent_dim: int = 4, max_iter: int = 1500, n_inducing: int = 25, seed: int = 0):
        super().__init__()
        self.latent_dim = check_positive_int(latent_dim, "latent_dim")
        self.max_iter = check_positive_int(max_iter, "max_iter")
        self.n_inducing = check_positive_int(n_inducing, "n_inducing")
        self.seed = int(seed)
        self.likelihood = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=Interval(1e-6, 1.0)).to(DTYPE)
        self.likelihood.noise = 1e-2
        self.model: _Model | None = None
        self.point_weights: torch.Tensor | None = None

    def fit(self, Y) -> "VariationalGPLVM":
        """Fit q(X), q(u) and the hyperparameters to targets Y (N, D), X started at PCA."""
        Y = as_tensor(Y, "Y", ndim=2)
        if Y.shape[0] < self.latent_dim + 2 or self.latent_dim > Y.shape[1]:
            raise ValueError(f"Y of shape {tuple(Y.shape)} is too small for latent_dim={self.latent_dim}")
        self.train_targets, self.point_weights = Y, None
        self.model = self._build(_pca(Y, self.latent_dim))
        self._optimise(self.max_iter)
        return self

    def refit(self, Y, X_init, point_weights=None, max_iter: int = 300) -> "VariationalGPLVM":
        """Fit to new targets Y (M, D) from latent means X_init (M, Q), keeping the kernel and
        noise hyperparameters as the start; ``point_weights`` (M,) weight the rows' terms."""
        self._require_fit()
        Y = as_tensor(Y, "Y", ndim=2)
        X_init = as_tensor(X_init, "X_init", ndim=2)
        if X_init.shape != (Y.shape[0], self.latent_dim):
            raise ValueError(f"X_init must have shape ({Y.shape[0]}, {self.latent_dim}), got {tuple(X_init.shape)}")
        kernel = self.model.covar_module.state_dict()
        self.train_targets = Y
        self.point_weights = None if point_weights is None else as_tensor(point_weights, "point_weights", ndim=1)
        self.model = self._build(X_init)
        self.model.covar_module.load_state_dict(kernel)
        self._optimise(check_positive_int(max_iter, "max_iter"))
        return self

    def _build(self, X_init: torch.Tensor) -> _Model:
        n_inducing = min(self.n_inducing, X_init.shape[0])
        return _Model(X_init, self.train_targets.shape[1], n_inducing).to(DTYPE)

    def _optimise(self, steps: int) -> None:
        model, Y = self.model, self.train_targets
        n = Y.shape[0]
        weights = torch.ones(n, dtype=DTYPE) if self.point_weights is None else self.point_weights
        model.train()
        self.likelihood.train()
        optimiser = torch.optim.Adam([*model.parameters(), *self.likelihood.parameters()], lr=0.01)
        with torch.random.fork_rng():
            torch.manual_seed(self.seed)
            for _ in range(steps):
                optimiser.zero_grad()
                X = model.sample_latent_variable()  # (N, Q), reparameterised
                f = model(X)  # batch of D over the N rows
                expected = self.likelihood.expected_log_prob(Y.T, f)  # (D, N)
                kl_u = model.variational_strategy.kl_divergence().sum()
                q_x = torch.distributions.Normal(model.X.q_mu, torch.nn.functional.softplus(model.X.q_log_sigma))
                kl_x = torch.distributions.kl_divergence(q_x, torch.distributions.Normal(0.0, 1.0)).sum()
                loss = -((expected * weights).sum() - kl_u - kl_x) / Y.numel()
                loss.backward()
                optimiser.step()
        model.eval()
        self.likelihood.eval()

    @property
    def latent(self) -> torch.Tensor:
        """Means of q(X): (N, Q)."""
        self._require_fit()
        return self.model.X.q_mu.detach()

    def predict(self, X) -> torch.Tensor:
        """Predictive mean of f at latent points (M, Q): (M, D)."""
        with torch.no_grad():
            return self.model(X).mean.T

    def project(self, Y, max_iter: int = 200) -> torch.Tensor:
        """Latent points of new targets Y (M, D): argmin ||predict(x) - y||^2 / (2 sigma^2) + ||x||^2 / 2
        per row, each started at the training latent mean with the nearest target."""
        nearest = torch.cdist(Y, self.train_targets).argmin(1)
        X = torch.nn.Parameter(self.latent[nearest].clone())
        self.predict(X.detach())  # the strategy caches its factors, here without a graph to the parameters
        optimiser = torch.optim.LBFGS([X], max_iter=max_iter, line_search_fn="strong_wolfe")
        noise = self.likelihood.noise.detach()

        def closure():
            optimiser.zero_grad()
            loss = ((self.model(X).mean.T - Y) ** 2).sum() / (2 * noise) + 0.5 * (X**2).sum()
            loss.backward()
            return loss

        optimiser.step(closure)
        self.zero_grad(set_to_none=True)
        return X.detach()

    def state(self) -> dict:
        """Settings, targets and parameters; :meth:`from_state` rebuilds the same fit.

        Named apart from ``state_dict``: on a torch Module that stays torch's (the parameters alone),
        which gpytorch and BoTorch rely on; the owning model's ``state_dict`` holds this one.
        """
        self._require_fit()
        state = {"latent_dim": self.latent_dim, "max_iter": self.max_iter, "n_inducing": self.n_inducing,
                 "seed": self.seed, "train_targets": self.train_targets, "model": self.model.state_dict(),
                 "likelihood": self.likelihood.state_dict()}
        if self.point_weights is not None:
            state["point_weights"] = self.point_weights
        return state

    @classmethod
    def from_state(cls, state: dict) -> "VariationalGPLVM":
        """The fit saved by :meth:`state`."""
        gp = cls(state["latent_dim"], state["max_iter"], state["n_inducing"], state["seed"])
        gp.train_targets, gp.point_weights = state["train_targets"], state.get("point_weights")
        gp.model = gp._build(state["model"]["X.q_mu"])
        gp.model.load_state_dict(state["model"])
        gp.likelihood.load_state_dict(state["likelihood"])
        gp.model.eval()
        gp.likelihood.eval()
        return gp

    def _require_fit(self) -> None:
        if self.model is None:
            raise RuntimeError("the Bayesian GPLVM is not fitted: call fit first")


class BayesianMIGPLVM(MIGPLVM):
    """:class:`MIGPLVM` whose GPLVM is the variational one (:class:`VariationalGPLVM`)."""

    def __init__(self, latent_dim: int = 4, weighting: str = "sqrt", mi_floor: float = 0.05,
                 mi_options: dict | None = None, max_iter: int = 1500):
        super().__init__(latent_dim, weighting, mi_floor, mi_options)
        self.gp = VariationalGPLVM(latent_dim, max_iter)

    @classmethod
    def from_state_dict(cls, state: dict) -> "BayesianMIGPLVM":
        transform = MIWeighting.from_state_dict(state["weighting"])
        gp = VariationalGPLVM.from_state(state["gplvm"])
        model = cls(gp.latent_dim, transform.weighting, transform.mi_floor, transform.mi_options, gp.max_iter)
        model.transform, model.gp, model._fitted = transform, gp, True
        return model
