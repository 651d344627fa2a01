"""CGP-UCB: a GP over (search point, context), UCB at the current context.

Krause & Ong, "Contextual Gaussian Process Bandit Optimization", NeurIPS 2011. A task may expose
``context`` (C,), e.g. the feeding task's bowl centre; observations made at other contexts share
what they tell through the context kernel (:class:`ContextualOptimizer`). Warm start from earlier
runs (:mod:`torchlatent.methods.warm_start`) feeds it.
"""

from __future__ import annotations

import warnings

import torch
from botorch.acquisition import UpperConfidenceBound, qUpperConfidenceBound
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms import Normalize, Standardize
from botorch.models.utils.gpytorch_modules import get_covar_module_with_dim_scaled_prior
from botorch.optim import optimize_acqf
from gpytorch.constraints import GreaterThan
from gpytorch.kernels import RBFKernel
from gpytorch.mlls import ExactMarginalLogLikelihood
from gpytorch.priors import LogNormalPrior

from torchlatent._checks import DTYPE, as_tensor, check_positive_int
from torchlatent.bo.kernels import normalised_projection, subspace_kernel
from torchlatent.bo.optimizer import BayesianOptimizer


class ContextualOptimizer(BayesianOptimizer):
    """CGP-UCB (Krause & Ong 2011): a GP over (point, context), UCB at the current context.

    The reward is modelled as f(x, c) ~ GP(0, k_x(x, x') k_c(c, c')) (their Sec. 4, product
    kernel), k_x an SE-ARD kernel on the box-normalised point with BoTorch's dimension-scaled
    lengthscale prior, k_c an SE-ARD kernel on (c - context) / context_scale with a
    LogNormal(0, 1) lengthscale prior (median: one context_scale); hyperparameters by type-II ML.
    The next point is argmax_x mu(x, c_t) + kappa sigma(x, c_t) over the box with the context
    held at c_t (``optimize_acqf(..., fixed_features=...)``): a far earlier context, once its
    lengthscale is fitted, has k_c ~ 0 and no say.

    Args:
        bounds: (2, Q) box of the points.
        context: (C,) the current context c_t; context_scale: (C,) or a number.
        kappa, num_restarts, raw_samples, seed, fit_maxiter, subspace: as :class:`BayesianOptimizer`
            (UCB only); with ``subspace`` k_x is the subspace kernel of the point.

    Example:
        >>> bo = ContextualOptimizer(gplvm.bounds, context=bowl, context_scale=0.05)
        >>> bo.observe(X_old, R_old, contexts=C_old)    # (M, Q), (M,), (M, C)
        >>> bo.observe(X_new, R_new)                    # at the current context
        >>> x_next = bo.suggest()                       # (1, Q) at the current context
    """

    def __init__(self, bounds, context, context_scale=1.0, kappa: float = 1.0, num_restarts: int = 8,
                 raw_samples: int = 256, seed: int = 0, fit_maxiter: int | None = None, subspace=None):
        super().__init__(bounds, kappa=kappa, num_restarts=num_restarts, raw_samples=raw_samples, seed=seed,
                         fit_maxiter=fit_maxiter, subspace=subspace)
        self.context = as_tensor(context, "context", ndim=1)
        scale = as_tensor(context_scale, "context_scale", ndim=(0, 1)).expand(self.context.shape[0]).clone()
        if not (scale > 0).all():
            raise ValueError(f"context_scale must be positive, got {scale.tolist()}")
        self.context_scale = scale
        self.train_C = torch.empty(0, self.context.shape[0], dtype=DTYPE)

    @property
    def n_context(self) -> int:
        return self.context.shape[0]

    def observe(self, X, R, contexts=None) -> None:
        """Add observations X (n, Q), rewards R (n,) made at ``contexts`` (n, C) (default: the current)."""
        n = as_tensor(X, "X", ndim=2).shape[0]
        C = self.context.expand(n, -1) if contexts is None else as_tensor(contexts, "contexts", ndim=2)
        if C.shape != (n, self.n_context):
            raise ValueError(f"contexts must have shape ({n}, {self.n_context}), got {tuple(C.shape)}")
        super().observe(X, R)
        self.train_C = torch.cat([self.train_C, C])

    def _inputs(self, X: torch.Tensor, C: torch.Tensor | None = None) -> torch.Tensor:
        C = self.context.expand(X.shape[0], -1) if C is None else C
        return torch.cat([X, C], -1)

    def fit(self) -> SingleTaskGP:
        """Fit the GP over (point, context) to all observations (type-II ML)."""
        if self.train_X.shape[0] < 2:
            raise ValueError(f"the surrogate needs at least 2 observations, got {self.train_X.shape[0]}")
        Q, C = self.bounds.shape[1], self.n_context
        box = torch.cat([self.bounds, torch.stack([self.context, self.context + self.context_scale])], 1)
        if self.subspace is None:
            k_x = get_covar_module_with_dim_scaled_prior(ard_num_dims=Q, active_dims=list(range(Q)))
        else:
            k_x = subspace_kernel(normalised_projection(self.subspace, self.bounds), active_dims=list(range(Q)))
        k_c = RBFKernel(ard_num_dims=C, active_dims=list(range(Q, Q + C)), lengthscale_prior=LogNormalPrior(0.0, 1.0),
                        lengthscale_constraint=GreaterThan(1e-3, transform=None, initial_value=1.0))
        model = SingleTaskGP(self._inputs(self.train_X, self.train_C), self.train_R.unsqueeze(-1),
                             covar_module=k_x * k_c, input_transform=Normalize(Q + C, bounds=box),
                             outcome_transform=Standardize(1))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*not standardized.*")
            warnings.filterwarnings("ignore", message=".*not contained to the unit cube.*")
            fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model), **self._fit_kwargs())
        self.model = model
        return model

    def context_lengthscale(self) -> torch.Tensor:
        """The fitted context lengthscales (C,), in context units."""
        model = self.model or self.fit()
        return model.covar_module.kernels[-1].lengthscale.detach().reshape(-1) * self.context_scale

    def relevance(self) -> float:
        """max_i k_c(c_t, c_i) / k_c(c_t, c_t) over the observations: how much the best-related
        observed context tells about the current one (1: observed here, ~0: only far contexts)."""
        scaled = (self.train_C - self.context) / self.context_lengthscale()
        return float(torch.exp(-0.5 * (scaled**2).sum(-1)).max())

    def suggest(self, q: int = 1, pending=None, bounds=None) -> torch.Tensor:
        """argmax of UCB at the current context over the box (or the sub-box ``bounds`` (2, Q), e.g.
        a trust region, clamped to the box); ``pending`` (P, Q) are points at the current context
        still being evaluated (joint qUCB). Returns (q, Q) points."""
        q = check_positive_int(q, "q")
        box = self.bounds if bounds is None else as_tensor(bounds, "bounds", ndim=2)
        if box.shape != self.bounds.shape or not (box[1] >= box[0]).all():
            raise ValueError(f"bounds must be (2, {self.bounds.shape[1]}) with lower <= upper, got {box.tolist()}")
        box = torch.maximum(torch.minimum(box, self.bounds[1]), self.bounds[0])
        pending = None if pending is None or len(pending) == 0 else as_tensor(pending, "pending", ndim=2)
        model = self.model or self.fit()
        beta = self.kappa**2
        acq = qUpperConfidenceBound(model, beta=beta) if q > 1 or pending is not None else \
            UpperConfidenceBound(model, beta=beta)
        if pending is not None:
            acq.set_X_pending(self._inputs(pending))
        Q = self.bounds.shape[1]
        bounds = torch.cat([box, self.context.expand(2, -1)], 1)
        fixed = {Q + j: float(v) for j, v in enumerate(self.context)}
        seed = self.seed + self.train_X.shape[0]
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            candidates, _ = optimize_acqf(acq, bounds=bounds, q=q, num_restarts=self.num_restarts,
                                          raw_samples=self.raw_samples, fixed_features=fixed,
                                          options={"seed": seed})
        return candidates.detach()[:, :Q].clamp(box[0], box[1])

    def predict(self, X) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and standard deviation (M,) of rewards at X (M, Q) at the current context."""
        X = as_tensor(X, "X", ndim=2)
        model = self.model or self.fit()
        with torch.no_grad():
            post = model.posterior(self._inputs(X))
        return post.mean.squeeze(-1), post.variance.clamp_min(0).sqrt().squeeze(-1)

    def state_dict(self) -> dict:
        """Settings and observations; :meth:`from_state_dict` rebuilds an identical optimiser."""
        return {**super().state_dict(), "context": self.context, "context_scale": self.context_scale,
                "train_C": self.train_C}

    @classmethod
    def from_state_dict(cls, state: dict) -> "ContextualOptimizer":
        """The optimiser saved by :meth:`state_dict` (the GP is refitted on first use)."""
        bo = cls(state["bounds"], state["context"], state["context_scale"], kappa=state["kappa"],
                 num_restarts=state["num_restarts"], raw_samples=state["raw_samples"], seed=state["seed"],
                 fit_maxiter=state.get("fit_maxiter"), subspace=state.get("subspace"))
        bo.bounds = state["bounds"]
        if state["train_X"].shape[0]:
            bo.observe(state["train_X"], state["train_R"], state["train_C"])
        return bo

