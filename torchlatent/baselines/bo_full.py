"""Bayesian optimisation on all D ProMP weights, without a latent space.

Default: BoTorch's ``SingleTaskGP`` with its dimension-scaled lengthscale prior (which keeps plain
GP-BO competitive in tens of dimensions) and the latent method's UCB, on the box spanned by the
demonstrations' weights, seeded like the latent methods with ``n_seed`` demonstrations: the same
optimiser, only the search space differs. Log expected improvement and the MAP SAAS surrogate
are options; on the feeding task both did worse (BENCHMARKS.md).
"""

from __future__ import annotations

import torch

from .._checks import check_positive_int
from ..bo import LatentBO
from ..history import History
from ..rollouts import Callback, DemoSet, RolloutRecorder
from ..runtime import seeded, torch_threads
from ..task import Task


def run_bo_full(task: Task, demos, n_iterations: int, n_seed: int = 10, seed: int = 0, n_basis: int = 11,
                acquisition: str = "ucb", surrogate: str = "gp", kappa: float = 1.0,
                callback: Callback | None = None, progress: bool = True) -> History:
    """``n_seed`` demos executed as they are, then ``n_iterations`` BO rollouts in weight space."""
    n_iterations = check_positive_int(n_iterations, "n_iterations", minimum=0)
    with torch_threads(), seeded(seed):
        data = DemoSet.from_task(task, demos, n_basis)
        seed_idx = data.seed_indices(n_seed, seed)
        history = History(data.rewards)
        execute = RolloutRecorder(task, data.promp, data.n_steps, history, n_seed + n_iterations, callback, progress)
        box = torch.stack([data.weights.min(0).values, data.weights.max(0).values])
        bo = LatentBO(box, kappa=kappa, seed=seed, acquisition=acquisition, surrogate=surrogate, num_restarts=4,
                      raw_samples=512)

        def step(w: torch.Tensor, phase: str) -> None:
            bo.observe(w.unsqueeze(0), torch.tensor([execute(w, w, phase).reward]))

        for i in seed_idx:
            step(data.weights[i], "seed")
        for _ in range(n_iterations):
            step(bo.suggest()[0], "search")
        execute.close()
    return history
