"""Algorithm 1 of the paper: learn a motion by UCB in the MI-GPLVM latent space."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ._checks import check_positive_int
from .bo import LatentBO
from .gplvm import MIGPLVM
from .history import History
from .promp import ProMP
from .rollouts import Callback, DemoSet, RolloutRecorder
from .runtime import seeded, torch_threads
from .task import Task


@dataclass
class LatentModel:
    """ProMP + MI-GPLVM fitted to demonstrations: latent points <-> trajectories.

    Attributes:
        promp: the fitted ProMP.
        gplvm: the fitted MIGPLVM.
        weights: (N, D) ProMP weights of the demonstrations.
        n_steps: time steps of decoded trajectories.
    """

    promp: ProMP
    gplvm: MIGPLVM
    weights: torch.Tensor
    n_steps: int

    def decode(self, X) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent points (M, Q) -> weights (M, D) and trajectories (M, n_steps, r)."""
        weights = self.gplvm.decode(X)
        return weights, self.promp.trajectory(weights, self.n_steps)


def fit_latent_model(demos, rewards, latent_dim: int = 4, weighting: str = "sqrt", n_basis: int = 11,
                     **gplvm_options) -> LatentModel:
    """Steps 1-5 of Algorithm 1: ProMP weights, their MI with the rewards, the MI-GPLVM.

    Args:
        demos: (N, T, r) demonstrations (or a sequence of (T_n, r)).
        rewards: (N,) their rewards.
        gplvm_options: further :class:`MIGPLVM` arguments (``mi_floor``, ``mi_options``, ...).
    """
    return _fit(DemoSet(demos, rewards, n_basis), latent_dim, weighting, gplvm_options)


def _fit(data: DemoSet, latent_dim: int, weighting: str, gplvm_options: dict) -> LatentModel:
    gplvm = MIGPLVM(latent_dim=latent_dim, weighting=weighting, **gplvm_options).fit(data.weights, data.rewards)
    return LatentModel(data.promp, gplvm, data.weights, data.n_steps)


def run_latent_bo(
    task: Task,
    demos,
    n_iterations: int,
    latent_dim: int = 4,
    weighting: str = "sqrt",
    n_seed: int = 10,
    kappa: float = 1.0,
    seed: int = 0,
    callback: Callback | None = None,
    n_basis: int = 11,
    gplvm_options: dict | None = None,
    bo_options: dict | None = None,
    progress: bool = True,
) -> History:
    """Algorithm 1 end to end.

    Demo rewards by ``task.reward``; ProMP fit; MI; MI-GPLVM; ``n_seed`` rollouts of the
    reprojections of randomly chosen demos seed the surrogate (the demos' own rewards are not
    used by it, as in the paper); then ``n_iterations`` UCB rollouts.

    Args:
        task: a :class:`torchlatent.Task`.
        demos: (N, T, r) demonstrations.
        n_iterations: search rollouts after the seed rollouts.
        weighting: ``"sqrt"``/``"linear"`` (MI-GPLVM) or ``"none"`` (plain GPLVM).
        callback: called as ``callback(record, history)`` after every rollout.
        gplvm_options, bo_options: further :class:`MIGPLVM` / :class:`LatentBO` arguments.
        progress: show a tqdm bar with the best distance (or reward) so far.

    Returns:
        The :class:`History` of the run; the same seed gives the same history.
    """
    n_iterations = check_positive_int(n_iterations, "n_iterations", minimum=0)
    with torch_threads(), seeded(seed):
        data = DemoSet.from_task(task, demos, n_basis)
        seed_idx = data.seed_indices(n_seed, seed)
        model = _fit(data, latent_dim, weighting, gplvm_options or {})
        gplvm = model.gplvm
        bo = LatentBO(gplvm, kappa=kappa, seed=seed, **(bo_options or {}))
        history = History(data.rewards, gplvm.mi, gplvm.latent, model=model, surrogate=bo)
        execute = RolloutRecorder(task, data.promp, data.n_steps, history, n_seed + n_iterations, callback, progress)

        def step(latent: torch.Tensor, phase: str) -> None:
            record = execute(latent, gplvm.decode(latent), phase)
            bo.observe(latent.unsqueeze(0), torch.tensor([record.reward]))

        for latent in gplvm.latent[seed_idx]:
            step(latent, "seed")
        for _ in range(n_iterations):
            step(bo.suggest()[0], "search")
        execute.close()
    return history
