"""Bayesian optimisation on all D ProMP weights, without a latent space.

Default: BoTorch's ``SingleTaskGP`` with its dimension-scaled lengthscale prior (which keeps plain
GP-BO competitive in tens of dimensions) and the latent method's UCB, on the box spanned by the
demonstrations' weights, seeded like the latent methods with ``n_seed`` demonstrations: the same
optimiser, only the search space differs. Log expected improvement and the MAP SAAS surrogate
are options; on the feeding task both did worse (README).
"""

from __future__ import annotations

import torch

from torchlatent.bo.optimizer import ACQUISITIONS, SURROGATES, BayesianOptimizer
from torchlatent.methods.base import SeededSurrogateMethod
from torchlatent.methods.options import Option


class BOFull(SeededSurrogateMethod):
    """``n_seed`` demos executed as they are, then BO proposals in weight space.

    Options: ``kappa`` (UCB weight), ``acquisition`` (``ucb`` | ``logei``), ``surrogate``
    (``gp`` | ``saas-map``).
    """

    name = "bo-full"
    OPTIONS = {
        "kappa": Option(1.0, "UCB exploration weight: mu + kappa sigma", low=0.0),
        "acquisition": Option("ucb", "acquisition function", choices=ACQUISITIONS),
        "surrogate": Option("gp", "surrogate: a GP with BoTorch's priors, or SAAS", choices=SURROGATES),
    }

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        box = torch.stack([self.demo_weights.min(0).values, self.demo_weights.max(0).values])
        o = self.options
        self.surrogate = BayesianOptimizer(box, kappa=o["kappa"], seed=self.seed, acquisition=o["acquisition"],
                                           surrogate=o["surrogate"], num_restarts=4, raw_samples=512)

    def _seed_point(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self.demo_weights[index], self.demo_weights[index]

    def _decode(self, points: torch.Tensor) -> torch.Tensor:
        return points

    def _state(self) -> dict:
        return {"surrogate": self.surrogate.state_dict(), "seed_queue": self.seed_queue}

    def _load_state(self, state: dict) -> None:
        self.surrogate = BayesianOptimizer.from_state_dict(state["surrogate"])
        self.seed_queue = state["seed_queue"]
