"""Algorithm 1 of the paper: learn a motion by UCB in the MI-GPLVM latent space."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import torch
from tqdm.auto import tqdm

from ._checks import as_tensor, check_positive_int
from .bo import LatentBO
from .gplvm import MIGPLVM
from .history import History, RolloutRecord
from .promp import ProMP, _as_demo_list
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


def fit_latent_model(
    demos,
    rewards,
    latent_dim: int = 4,
    weighting: str = "sqrt",
    n_basis: int = 11,
    **gplvm_options,
) -> LatentModel:
    """Steps 1-5 of Algorithm 1: ProMP weights, their MI with the rewards, the MI-GPLVM.

    Args:
        demos: (N, T, r) demonstrations (or a sequence of (T_n, r)).
        rewards: (N,) their rewards.
        gplvm_options: further :class:`MIGPLVM` arguments (``mi_floor``, ``mi_options``, ...).
    """
    demo_list = _as_demo_list(demos, "demos")
    rewards = as_tensor(rewards, "rewards", ndim=1)
    if rewards.shape[0] != len(demo_list):
        raise ValueError(f"rewards has {rewards.shape[0]} entries for {len(demo_list)} demos")
    promp = ProMP(n_basis=n_basis)
    W = promp.fit(demo_list)
    gplvm = MIGPLVM(latent_dim=latent_dim, weighting=weighting, **gplvm_options).fit(W, rewards)
    n_steps = int(torch.tensor([d.shape[0] for d in demo_list]).median())
    return LatentModel(promp, gplvm, W, n_steps)


def run_latent_bo(
    task: Task,
    demos,
    n_iterations: int,
    latent_dim: int = 4,
    weighting: str = "sqrt",
    n_seed: int = 10,
    kappa: float = 1.0,
    seed: int = 0,
    callback: Callable[[RolloutRecord, History], None] | None = None,
    n_basis: int = 11,
    gplvm_options: dict | None = None,
    bo_options: dict | None = None,
    resume: History | None = None,
    progress: bool = True,
) -> History:
    """Algorithm 1 end to end.

    Demo rewards by ``task.reward``; ProMP fit; MI; MI-GPLVM; ``n_seed`` rollouts of the
    reprojections of randomly chosen demos seed the surrogate (the demos' own rewards are not
    used by it); then ``n_iterations`` UCB rollouts.

    Args:
        task: a :class:`torchlatent.Task`.
        demos: (N, T, r) demonstrations.
        n_iterations: search rollouts after the seed rollouts.
        callback: called as ``callback(record, history)`` after every rollout.
        resume: a history of an interrupted run with the same arguments: its rollouts are
            replayed (not executed again) and the run continues with the next one.
        progress: show a tqdm bar with the best distance (or reward) so far.

    Returns:
        The :class:`History` of the run.
    """
    n_iterations = check_positive_int(n_iterations, "n_iterations", minimum=0)
    n_seed = check_positive_int(n_seed, "n_seed", minimum=2)
    demo_list = _as_demo_list(demos, "demos")
    if n_seed > len(demo_list):
        raise ValueError(f"n_seed={n_seed} exceeds the number of demos {len(demo_list)}")
    start = time.perf_counter()
    with torch_threads(), seeded(seed):
        demo_rewards = torch.tensor([float(task.reward(d)) for d in demo_list], dtype=torch.float64)
        model = fit_latent_model(demo_list, demo_rewards, latent_dim, weighting, n_basis, **(gplvm_options or {}))
        history = History(demo_rewards, model.gplvm.mi, model.gplvm.latent)
        bo = LatentBO(model.gplvm, kappa=kappa, seed=seed, **(bo_options or {}))
        generator = torch.Generator().manual_seed(seed)
        seed_idx = torch.randperm(len(demo_list), generator=generator)[:n_seed]
        replay = list(resume.records) if resume is not None else []
        bar = tqdm(total=n_seed + n_iterations, disable=not progress, desc="rollouts")

        def execute(latent: torch.Tensor, phase: str) -> None:
            k = len(history.records)
            weights, path = model.decode(latent.unsqueeze(0))
            if k < len(replay):
                record = replay[k]
                if record.phase != phase or not torch.allclose(record.latent, latent, atol=1e-6):
                    raise ValueError(f"resume: rollout {k} of the saved history differs from this run's")
            else:
                rollout = task.rollout(path[0])
                record = RolloutRecord(k, phase, latent, weights[0], rollout.executed, float(rollout.reward),
                                       time.perf_counter() - start, dict(rollout.info or {}))
            history.records.append(record)
            bo.observe(latent.unsqueeze(0), torch.tensor([record.reward]))
            best = history.best()
            bar.set_postfix(best=_progress_label(best), refresh=False)
            bar.update()
            if callback is not None and k >= len(replay):
                callback(record, history)

        for latent in model.gplvm.latent[seed_idx]:
            execute(latent, "seed")
        for _ in range(n_iterations):
            execute(bo.suggest()[0], "search")
        bar.close()
    return history


def _progress_label(record: RolloutRecord) -> str:
    if "distance_m" in record.info:
        return f"{100 * record.info['distance_m']:.2f} cm"
    return f"{record.reward:.4g}"
