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

from .._checks import DTYPE, as_tensor, check_positive_int
from ..history import History
from ..rollouts import Callback, DemoSet, RolloutRecorder
from ..runtime import seeded, torch_threads
from ..task import Task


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


def run_reps(task: Task, demos, budget: int, epsilon: float = 0.25, batch: int = 10, shrinkage: float = 0.5,
             seed: int = 0, n_basis: int = 11, callback: Callback | None = None, progress: bool = True) -> History:
    """REPS from the demonstrations: their weights and rewards are the first batch.

    Each later iteration samples ``batch`` weights from the policy and executes them, until
    ``budget`` rollouts are spent (all recorded with phase ``"search"``).
    """
    budget = check_positive_int(budget, "budget")
    batch = check_positive_int(batch, "batch", minimum=2)
    with torch_threads(), seeded(seed):
        data = DemoSet.from_task(task, demos, n_basis)
        history = History(data.rewards)
        execute = RolloutRecorder(task, data.promp, data.n_steps, history, budget, callback, progress)
        D = data.weights.shape[1]
        jitter = 1e-9 * torch.eye(D, dtype=DTYPE)
        mu, Sigma = reps_update(data.weights, data.rewards, data.promp.mu_w, data.promp.Sigma_w + jitter,
                                epsilon, shrinkage)
        generator = torch.Generator().manual_seed(seed)
        while len(history.records) < budget:
            chol = torch.linalg.cholesky(Sigma + jitter)
            n = min(batch, budget - len(history.records))
            samples = mu + torch.randn(n, D, dtype=DTYPE, generator=generator) @ chol.T
            returns = torch.tensor([execute(w, w, "search").reward for w in samples], dtype=DTYPE)
            if n == batch:
                mu, Sigma = reps_update(samples, returns, mu, Sigma, epsilon, shrinkage)
        execute.close()
    return history
