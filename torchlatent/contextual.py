"""Contexts and warm start: what earlier runs at other contexts (bowl positions) tell a new run.

A task may expose ``context`` (C,), e.g. the feeding task's bowl centre; every trial records it.
A new run is warm-started from earlier runs' directories: their executed weights, rewards and
contexts are mapped into the new method's search space (the latent methods project them into
their latent space) and enter a contextual GP (Krause & Ong, "Contextual Gaussian Process Bandit
Optimization", NeurIPS 2011) over (search point, context), whose UCB is maximised at the new
context (:class:`ContextualOptimizer`).

    >>> earlier = read_earlier_runs(["runs/bowl_a", "runs/bowl_b"], n_basis=11, n_dof=3, context=bowl)
    >>> method.warm_start(earlier)        # a method with supports_warm_start = True

The method protocol of warm start: a method that can use it sets ``supports_warm_start = True``
and implements ``warm_start(earlier: WarmStart)`` before its first ask; with zero earlier
rollouts and no first proposals it must leave the method exactly as it was.
:func:`warm_start_method` refuses every other method.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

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

from ._checks import DTYPE, as_tensor, check_positive_int
from .bo import BayesianOptimizer
from .run_directory import RunDirectory, RunDirectoryError

# Earlier runs stand in for the seed trials when the fitted context kernel correlates the new
# context with one of theirs at least this much (k_c = 0.5: 1.18 context lengthscales away).
RELEVANCE = 0.5


@dataclass
class WarmStart:
    """What a method is warm-started with.

    Attributes:
        weights: (M, D) executed ProMP weights of earlier runs' finished trials.
        rewards: (M,) their rewards; contexts: (M, C) the contexts they were executed in.
        context: (C,) the new run's context; context_scale: (C,) the length over which contexts
            share what is learned (the prior median of the context lengthscale), in context units.
        first: (K, D) weights to propose before anything else (e.g. the ProMP conditioned on the
            task's via-points for this context); K may be 0.
    """

    weights: torch.Tensor
    rewards: torch.Tensor
    contexts: torch.Tensor
    context: torch.Tensor
    context_scale: torch.Tensor
    first: torch.Tensor

    @property
    def n_rollouts(self) -> int:
        return self.weights.shape[0]


def warm_start_methods() -> list[str]:
    """The names of the registered methods with ``supports_warm_start``, sorted."""
    from .method import registry

    return sorted(name for name, cls in registry().items() if getattr(cls, "supports_warm_start", False))


def warm_start_method(method, earlier: WarmStart) -> None:
    """``method.warm_start(earlier)``, or ValueError naming a method that cannot use it."""
    if not getattr(method, "supports_warm_start", False):
        raise ValueError(f"method {method.name!r} cannot use warm_start or a via-point hint; methods that can: "
                         f"{', '.join(warm_start_methods())}")
    method.warm_start(earlier)


def check_greedy_batches(options: dict) -> None:
    """ValueError unless ``options["batch_acquisition"]`` is ``"greedy"``: the contextual
    surrogate of a warm start builds its batches greedily only."""
    if options["batch_acquisition"] != "greedy":
        raise ValueError(f"batch_acquisition={options['batch_acquisition']!r} does not combine with a "
                         "warm start from earlier runs (its contextual surrogate batches greedily)")


def context_of(task) -> torch.Tensor | None:
    """The task's context (C,) as float64, or None for a task without one."""
    context = getattr(task, "context", None)
    return None if context is None else as_tensor(context, "task.context", ndim=1)


def context_scale_of(task, context: torch.Tensor) -> torch.Tensor:
    """``task.context_scale`` (a number or (C,)) as (C,); 1 per context unit if the task has none."""
    scale = as_tensor(getattr(task, "context_scale", 1.0), "task.context_scale", ndim=(0, 1))
    scale = scale.expand(context.shape[0]).clone()
    if not (scale > 0).all():
        raise ValueError(f"task.context_scale must be positive, got {scale.tolist()}")
    return scale


def via_points_of(task, demos) -> tuple[torch.Tensor, torch.Tensor]:
    """``task.via_points(demos)``: phases (K,) and points (K, r) a path for the task's context
    should pass; ValueError for a task that offers none."""
    via = task.via_points(demos) if hasattr(task, "via_points") else None
    if via is None:
        raise ValueError(f"via_point_hint: the task {type(task).__name__} offers no via-points for its context")
    return via


def read_earlier_runs(directories, n_basis: int, n_dof: int, context, context_scale=None,
                      first=None) -> WarmStart:
    """The finished trials of earlier runs (failed ones left out) for a run at ``context``.

    Args:
        directories: run (study) directories of any method, same demonstrations or not.
        n_basis, n_dof: the new run's ProMP layout; runs with another one are refused.
        context: (C,) the new run's context; context_scale: (C,) or None (ones).
        first: (K, D) first proposals, or None.

    Raises:
        ValueError: a directory that holds no study, a run without a recorded context, or one
            whose DoF layout or context dimension differs, naming the directory.
    """
    context = as_tensor(context, "context", ndim=1)
    scale = as_tensor(1.0 if context_scale is None else context_scale, "context_scale", ndim=(0, 1))
    scale = scale.expand(context.shape[0]).clone()
    D = n_basis * n_dof
    weights, rewards, contexts = [], [], []
    for directory in directories:
        run = RunDirectory(directory)
        if not run.has_study:
            raise ValueError(f"warm_start run {run.path} holds no study (study.json is missing)")
        spec = run.read_json(run.study)
        if spec.get("context") is None:
            raise ValueError(f"warm_start run {run.path} recorded no context (its task has none, or an older "
                             "version made it); it cannot warm-start a contextual run")
        entries = [e for e in run.read_jsonl(run.rollouts) if e.get("state", "complete") == "complete"]
        dims = len(entries[0]["weights"]) if entries else D
        if spec.get("n_basis") != n_basis or dims != D:
            raise ValueError(f"warm_start run {run.path} has {dims // spec.get('n_basis', 1)} DoF x "
                             f"{spec.get('n_basis')} basis functions, this run {n_dof} x {n_basis}: runs of "
                             "another robot or DoF layout cannot warm-start it")
        if len(spec["context"]) != context.shape[0]:
            raise ValueError(f"warm_start run {run.path} has a context of {len(spec['context'])} values, this "
                             f"run {context.shape[0]}")
        for entry in entries:
            weights.append(entry["weights"])
            rewards.append(entry["reward"])
            contexts.append(entry.get("context", spec["context"]))
    as_t = lambda values, shape: torch.tensor(values, dtype=DTYPE).reshape(shape)
    first = torch.empty(0, D, dtype=DTYPE) if first is None else as_tensor(first, "first", ndim=2)
    return WarmStart(as_t(weights, (-1, D)), as_t(rewards, (-1,)), as_t(contexts, (-1, context.shape[0])),
                     context, scale, first)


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
        kappa, num_restarts, raw_samples, seed: as :class:`BayesianOptimizer` (UCB only).

    Example:
        >>> bo = ContextualOptimizer(gplvm.bounds, context=bowl, context_scale=0.05)
        >>> bo.observe(X_old, R_old, contexts=C_old)    # (M, Q), (M,), (M, C)
        >>> bo.observe(X_new, R_new)                    # at the current context
        >>> x_next = bo.suggest()                       # (1, Q) at the current context
    """

    def __init__(self, bounds, context, context_scale=1.0, kappa: float = 1.0, num_restarts: int = 8,
                 raw_samples: int = 256, seed: int = 0):
        super().__init__(bounds, kappa=kappa, num_restarts=num_restarts, raw_samples=raw_samples, seed=seed)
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
        k_x = get_covar_module_with_dim_scaled_prior(ard_num_dims=Q, active_dims=list(range(Q)))
        k_c = RBFKernel(ard_num_dims=C, active_dims=list(range(Q, Q + C)), lengthscale_prior=LogNormalPrior(0.0, 1.0),
                        lengthscale_constraint=GreaterThan(1e-3, transform=None, initial_value=1.0))
        model = SingleTaskGP(self._inputs(self.train_X, self.train_C), self.train_R.unsqueeze(-1),
                             covar_module=k_x * k_c, input_transform=Normalize(Q + C, bounds=box),
                             outcome_transform=Standardize(1))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*not standardized.*")
            warnings.filterwarnings("ignore", message=".*not contained to the unit cube.*")
            fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
        self.model = model
        return model

    def context_lengthscale(self) -> torch.Tensor:
        """The fitted context lengthscales (C,), in context units."""
        model = self.model or self.fit()
        return model.covar_module.kernels[1].lengthscale.detach().reshape(-1) * self.context_scale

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

    def state(self) -> dict:
        """Settings and observations; :meth:`from_state` rebuilds an identical optimiser."""
        return {**super().state(), "context": self.context, "context_scale": self.context_scale,
                "train_C": self.train_C}

    @classmethod
    def from_state(cls, state: dict) -> "ContextualOptimizer":
        """The optimiser saved by :meth:`state` (the GP is refitted on first use)."""
        bo = cls(state["bounds"], state["context"], state["context_scale"], kappa=state["kappa"],
                 num_restarts=state["num_restarts"], raw_samples=state["raw_samples"], seed=state["seed"])
        bo.bounds = state["bounds"]
        if state["train_X"].shape[0]:
            bo.observe(state["train_X"], state["train_R"], state["train_C"])
        return bo


def is_contextual_state(state: dict) -> bool:
    """True for a :meth:`ContextualOptimizer.state`."""
    return "train_C" in state


def resolve_runs(directories, own=None) -> list[str]:
    """``directories`` as resolved paths; the run's own directory among them is refused."""
    if isinstance(directories, (str, Path)):
        raise ValueError(f"warm_start must be a list of run directories, got {directories!r}")
    paths = [str(Path(d).resolve()) for d in directories]
    if own is not None and str(Path(own).resolve()) in paths:
        raise RunDirectoryError(f"warm_start lists the run's own directory {own}")
    return paths
