"""Episodic Relative Entropy Policy Search on ProMP weights (Peters, Muelling & Altun 2010).

Policy N(mu, Sigma) over weights. Given samples w_i with returns J_i, the temperature eta
minimises the dual g(eta) = eta * eps + eta * log mean_i exp((J_i - max J) / eta) + max J, which
bounds KL(new || old) by eps; the new policy is the weighted ML fit with d_i = exp((J_i - max J) / eta).
The new covariance is shrunk towards the old one, Sigma = (1 - s) Sigma_ML + s Sigma_old, so that a
batch smaller than D does not collapse it.
"""

from __future__ import annotations

import math

import torch

from torchlatent._checks import DTYPE, as_tensor
from torchlatent.methods.base import Method, Proposal
from torchlatent.methods.options import Option


def reps_temperature(returns: torch.Tensor, epsilon: float) -> float:
    """eta minimising the REPS dual for returns (n,) and KL bound ``epsilon``."""
    J = returns - returns.max()
    n = J.shape[0]
    scale = J.abs().max().clamp_min(1e-12).item()

    def dual(log_eta: float) -> float:
        eta = math.exp(log_eta)
        return eta * epsilon + eta * (torch.logsumexp(J / eta, 0) - math.log(n)).item()

    # g is convex in eta; golden-section search on log(eta) over a wide bracket.
    lo, hi = math.log(scale) - 15, math.log(scale) + 10
    ratio = (math.sqrt(5) - 1) / 2
    a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    fa, fb = dual(a), dual(b)
    for _ in range(100):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - ratio * (hi - lo)
            fa = dual(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + ratio * (hi - lo)
            fb = dual(b)
    return math.exp(0.5 * (lo + hi))


def reps_update(W, returns, mu, Sigma, epsilon: float, shrinkage: float = 0.5) -> tuple[torch.Tensor, torch.Tensor]:
    """One REPS step: samples W (n, D) with returns (n,) -> new mean (D,) and covariance (D, D)."""
    W = as_tensor(W, "W", ndim=2)
    returns = as_tensor(returns, "returns", ndim=1)
    if not epsilon > 0:
        raise ValueError(f"epsilon must be > 0, got {epsilon!r}")
    eta = reps_temperature(returns, epsilon)
    d = torch.softmax((returns - returns.max()) / eta, 0)
    mu_new = d @ W
    centred = W - mu_new
    Sigma_ml = (centred * d[:, None]).T @ centred
    Sigma_new = (1 - shrinkage) * Sigma_ml + shrinkage * Sigma
    return mu_new, 0.5 * (Sigma_new + Sigma_new.T)


class REPS(Method):
    """REPS from the demonstrations: their weights and rewards are the first batch.

    Each later batch of ``batch`` weights is sampled from the policy; the policy is updated once
    every sample of the batch is told. Every proposal has phase ``"search"``.

    Options: ``epsilon`` (KL bound; the paper's 0.25 and 1.0), ``batch``, ``shrinkage``.
    """

    name = "reps"
    OPTIONS = {
        "epsilon": Option(0.25, "KL bound of an update (paper: 0.25 and 1.0)", low=0.0, low_open=True),
        "batch": Option(10, "rollouts per update", low=2),
        "shrinkage": Option(0.5, "weight of the previous covariance in an update", low=0.0, high=1.0),
    }

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        o = self.options
        W = self.demo_weights
        D = W.shape[1]
        self.jitter = 1e-9 * torch.eye(D, dtype=DTYPE)
        mu_w = W.mean(0)
        Sigma_w = (W - mu_w).T @ (W - mu_w) / W.shape[0]
        self.mu, self.Sigma = reps_update(W, self.demo_rewards, mu_w, Sigma_w + self.jitter, o["epsilon"],
                                          o["shrinkage"])
        self.generator = torch.Generator().manual_seed(self.seed)
        self.batch = torch.empty(0, D, dtype=DTYPE)  # samples of the current batch
        self.batch_rewards = torch.full((0,), math.nan, dtype=DTYPE)
        self.n_issued = 0

    def _propose(self, n: int, pending: list[Proposal]):
        proposals = []
        for _ in range(n):
            if self.n_issued == self.batch.shape[0]:
                if self.batch.shape[0] and torch.isnan(self.batch_rewards).any():
                    raise ValueError("REPS: tell the rewards of the current batch before asking for more")
                chol = torch.linalg.cholesky(self.Sigma + self.jitter)
                size = self.options["batch"]
                noise = torch.randn(size, self.mu.shape[0], dtype=DTYPE, generator=self.generator)
                self.batch = self.mu + noise @ chol.T
                self.batch_rewards = torch.full((size,), math.nan, dtype=DTYPE)
                self.n_issued = 0
            w = self.batch[self.n_issued]
            self.n_issued += 1
            proposals.append((w, w, "search"))
        return proposals

    def ask_limit(self) -> int:
        if self.n_issued < self.batch.shape[0]:
            return self.batch.shape[0] - self.n_issued
        return 0 if torch.isnan(self.batch_rewards).any() else self.options["batch"]

    def _observe(self, proposals: list[Proposal], rewards: torch.Tensor) -> None:
        for proposal, reward in zip(proposals, rewards):
            index = self._batch_index(proposal)
            self.batch_rewards[index] = reward
        if self.n_issued == self.batch.shape[0] and not torch.isnan(self.batch_rewards).any():
            self.mu, self.Sigma = reps_update(self.batch, self.batch_rewards, self.mu, self.Sigma,
                                              self.options["epsilon"], self.options["shrinkage"])

    def _batch_index(self, proposal: Proposal) -> int:
        matches = (self.batch == proposal.weights).all(1).nonzero().flatten()
        if not matches.numel():
            raise ValueError(f"proposal {proposal.id} is not from REPS's current batch")
        return int(matches[0])

    def _state(self) -> dict:
        return {"mu": self.mu, "Sigma": self.Sigma, "generator": self.generator.get_state(), "batch": self.batch,
                "batch_rewards": self.batch_rewards, "n_issued": self.n_issued}

    def _load_state(self, state: dict) -> None:
        self.mu, self.Sigma, self.batch = state["mu"], state["Sigma"], state["batch"]
        self.batch_rewards, self.n_issued = state["batch_rewards"].clone(), int(state["n_issued"])
        self.generator.set_state(state["generator"])
