"""TuRBO-1 on all D ProMP weights (Eriksson et al., NeurIPS 2019), written from the paper.

The domain is the demonstrations' weight box (widened by ``box_margin`` of its width on each
side), scaled to the unit cube. One trust region (:class:`torchlatent.bo.trust_region.TrustRegion`,
the paper's rules) is centred at the best observation since the last restart; the local GP (ARD
Matern-5/2, constant mean, type-II ML; inputs in the unit cube, rewards standardised) is fitted to
the observations since that restart; the next point is the Thompson sample: the argmax of one
posterior sample path over ``n_candidates`` scrambled-Sobol points of the trust region. Points
still being executed enter as kriging believers (observed at the posterior mean). The initial
design is ``n_seed`` demonstrations, as for bo-full; a region that has shrunk below L_min restarts
with a fresh design of ``n_seed`` scrambled-Sobol points of the domain, the old data set aside.
"""

from __future__ import annotations

import warnings

import gpytorch
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms import Standardize
from gpytorch.constraints import Interval
from gpytorch.mlls import ExactMarginalLogLikelihood

from torchlatent._checks import DTYPE
from torchlatent.bo.trust_region import TrustRegion, lengthscales_of
from torchlatent.methods.base import Method, Proposal
from torchlatent.methods.options import Option


def local_gp(X: torch.Tensor, R: torch.Tensor, seed: int) -> SingleTaskGP:
    """TuRBO's local GP on unit-cube inputs X (n, d) and rewards R (n,), fitted by type-II ML.

    ARD Matern-5/2 with lengthscales in [0.005, 2], output scale in [0.05, 20] and noise in
    [5e-4, 0.2] (standardised units), constant mean.
    """
    d = X.shape[1]
    kernel = gpytorch.kernels.ScaleKernel(
        gpytorch.kernels.MaternKernel(nu=2.5, ard_num_dims=d, lengthscale_constraint=Interval(0.005, 2.0)),
        outputscale_constraint=Interval(0.05, 20.0))
    likelihood = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=Interval(5e-4, 0.2))
    model = SingleTaskGP(X, R.unsqueeze(-1), likelihood=likelihood, covar_module=kernel,
                         outcome_transform=Standardize(1))
    with warnings.catch_warnings(), torch.random.fork_rng():
        warnings.filterwarnings("ignore", message=".*not standardized.*")
        torch.manual_seed(seed)
        fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
    return model


class TuRBO(Method):
    """TuRBO-1 in the full weight space.

    Options: ``n_candidates`` (Thompson-sampling candidates per proposal), ``failure_tolerance``
    (tau_fail; 0: the paper's ceil(max(4, D) / q) = 33 at D = 33, q = 1), ``length_init``
    (L_init, paper 0.8), ``box_margin`` (domain = demos' weight box widened by this fraction of
    its width on each side).

    Example:
        >>> method = TuRBO(W, R, seed=0, n_seed=10)
        >>> [p] = method.ask()                   # p.weights == p.point, (D,)
        >>> method.tell([p], [reward])
    """

    name = "turbo-full"
    OPTIONS = {
        "n_candidates": Option(1000, "Thompson-sampling candidates per step", low=1),
        "failure_tolerance": Option(0, "tau_fail (0: max(4, D))", low=0),
        "length_init": Option(0.8, "initial trust-region side, in units of the box", low=0.5**7, high=1.6),
        "box_margin": Option(0.0, "margin added to the demos' box, as a fraction of its width", low=0.0),
    }

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        W = self.demo_weights
        low, high = W.min(0).values, W.max(0).values
        margin = self.options["box_margin"] * (high - low)
        self.low, self.width = low - margin, (high - low + 2 * margin).clamp_min(1e-9)
        self.region = self._new_region()
        self.design = W[self.seed_indices()]  # initial design still to propose, (n, D)
        self.train_W = torch.empty(0, W.shape[1], dtype=DTYPE)  # observations since the last restart
        self.train_R = torch.empty(0, dtype=DTYPE)
        self.n_observed = 0
        self.sampled: list[int] = []  # ids of pending Thompson-sampled proposals (they count for the region)

    def _new_region(self) -> TrustRegion:
        D = self.demo_weights.shape[1]
        return TrustRegion(D, length_init=self.options["length_init"],
                           failure_tolerance=self.options["failure_tolerance"])

    def _unit(self, W: torch.Tensor) -> torch.Tensor:
        return (W - self.low) / self.width

    def ask_limit(self) -> int | None:
        """Any number once two observations of the current region are in; before that the rest
        of its design (the Thompson samples need their rewards)."""
        return None if self.train_W.shape[0] >= 2 else int(self.design.shape[0])

    def _propose(self, n: int, pending: list[Proposal]):
        proposals = []
        while len(proposals) < n and self.design.shape[0]:
            w, self.design = self.design[0], self.design[1:]
            proposals.append((w, w, "seed" if self.region.n_restarts == 0 else "search"))
        if len(proposals) < n:
            waiting = [p.weights for p in pending] + [w for w, _, _ in proposals]
            for w in self._thompson(n - len(proposals), torch.stack(waiting) if waiting else None):
                self.sampled.append(self.n_proposed + len(proposals))
                proposals.append((w, w, "search"))
        return proposals

    def _thompson(self, q: int, pending: torch.Tensor | None) -> torch.Tensor:
        """q Thompson samples (q, D) from the trust region around the incumbent."""
        if self.train_W.shape[0] < 2:
            raise ValueError("turbo-full needs at least 2 observations before its first search proposal; "
                             "tell the seed proposals first (n_seed >= 2)")
        step = self.seed + 1000 * self.region.n_restarts + self.n_observed
        X, R = self._unit(self.train_W), self.train_R
        model = local_gp(X, R, step)
        centre = X[R.argmax()]
        box = self.region.box(centre, lengthscales_of(model))
        if pending is not None:
            with torch.no_grad():
                believed = model.posterior(self._unit(pending)).mean
            model = model.condition_on_observations(self._unit(pending), believed)
        sobol = torch.quasirandom.SobolEngine(X.shape[1], scramble=True, seed=step)
        candidates = box[0] + (box[1] - box[0]) * sobol.draw(self.options["n_candidates"], dtype=DTYPE)
        with torch.no_grad(), torch.random.fork_rng():
            torch.manual_seed(step)
            samples = model.posterior(candidates).rsample(torch.Size([q])).squeeze(-1)  # (q, n_candidates)
        chosen = []
        for sample in samples:
            if chosen:
                sample = sample.clone()
                sample[torch.tensor(chosen)] = -torch.inf
            chosen.append(int(sample.argmax()))
        return self.low + self.width * candidates[chosen]

    def _observe(self, proposals: list[Proposal], rewards: torch.Tensor) -> None:
        W = torch.stack([p.weights for p in proposals])
        sampled = torch.tensor([p.id in self.sampled for p in proposals])
        if sampled.any() and self.train_R.numel():
            self.region.update(float(self.train_R.max()), rewards[sampled])
        told = {p.id for p in proposals}
        self.sampled = [i for i in self.sampled if i not in told]
        self.train_W, self.train_R = torch.cat([self.train_W, W]), torch.cat([self.train_R, rewards])
        self.n_observed += len(proposals)
        if self.region.expired:
            self._restart()

    def _restart(self) -> None:
        """Set the data aside; a fresh region and a Sobol design of n_seed points of the domain."""
        self.region.restart()
        D = self.demo_weights.shape[1]
        sobol = torch.quasirandom.SobolEngine(D, scramble=True, seed=self.seed + 1000 * self.region.n_restarts)
        self.design = self.low + self.width * sobol.draw(max(self.n_seed, 2), dtype=DTYPE)
        self.train_W = torch.empty(0, D, dtype=DTYPE)
        self.train_R = torch.empty(0, dtype=DTYPE)

    def _state(self) -> dict:
        return {"region": self.region.state_dict(), "design": self.design, "train_W": self.train_W,
                "train_R": self.train_R, "n_observed": self.n_observed, "sampled": list(self.sampled)}

    def _load_state(self, state: dict) -> None:
        self.region = TrustRegion.from_state_dict(state["region"])
        self.design, self.train_W, self.train_R = state["design"], state["train_W"], state["train_R"]
        self.n_observed = int(state["n_observed"])
        self.sampled = [int(i) for i in state["sampled"]]
