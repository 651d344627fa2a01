"""Executing ProMP weights on a task and recording the result: shared by every method."""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
from tqdm.auto import tqdm

from ._checks import as_tensor, check_positive_int
from .history import History, RolloutRecord
from .promp import ProMP, _as_demo_list
from .task import Task

Callback = Callable[[RolloutRecord, History], None]


class RolloutRecorder:
    """Turns weights into a trajectory, executes it on ``task`` and appends the record.

    Args:
        task: where to execute.
        promp: the fitted ProMP that maps weights (D,) to trajectories (n_steps, r).
        n_steps: time steps of each commanded trajectory.
        history: the history to append to.
        total: planned number of rollouts (for the progress bar).
        callback: called as ``callback(record, history)`` after every rollout.
        progress: show a tqdm bar with the best distance (or reward) so far.
    """

    def __init__(self, task: Task, promp: ProMP, n_steps: int, history: History, total: int,
                 callback: Callback | None = None, progress: bool = True):
        self.task, self.promp, self.n_steps, self.history = task, promp, n_steps, history
        self.callback = callback
        self.start = time.perf_counter()
        self.bar = tqdm(total=total, disable=not progress, desc="rollouts")

    def __call__(self, point: torch.Tensor, weights: torch.Tensor, phase: str) -> RolloutRecord:
        """Execute ``weights`` (D,), found at search-space ``point``, in ``phase``."""
        trajectory = self.promp.trajectory(weights, self.n_steps)
        rollout = self.task.rollout(trajectory)
        executed = torch.as_tensor(rollout.executed, dtype=torch.float64)
        record = RolloutRecord(len(self.history.records), phase, point.detach().clone(), weights.detach().clone(),
                               executed, trajectory, float(rollout.reward), time.perf_counter() - self.start,
                               dict(rollout.info or {}))
        self.history.records.append(record)
        best = self.history.best()
        self.bar.set_postfix(best=_progress_label(best), refresh=False)
        self.bar.update()
        if self.callback is not None:
            self.callback(record, self.history)
        return record

    def close(self) -> None:
        self.bar.close()


def _progress_label(record: RolloutRecord) -> str:
    if "distance_m" in record.info:
        return f"{100 * record.info['distance_m']:.2f} cm"
    return f"{record.reward:.4g}"


class DemoSet:
    """Demonstrations with their rewards and ProMP fit: the starting point of every method.

    Args:
        demos: (N, T, r) demonstrations, or a sequence of (T_n, r).
        rewards: (N,) their rewards.

    Attributes:
        trajectories: the N (T_n, r) demonstrations.
        rewards: (N,) their rewards.
        promp: ProMP fitted to them.
        weights: (N, D) their ProMP weights.
        n_steps: time steps of commanded trajectories (the median demo length).
    """

    def __init__(self, demos, rewards, n_basis: int = 11):
        self.trajectories = _as_demo_list(demos, "demos")
        self.rewards = as_tensor(rewards, "rewards", ndim=1)
        if self.rewards.shape[0] != len(self.trajectories):
            raise ValueError(f"rewards has {self.rewards.shape[0]} entries for {len(self.trajectories)} demos")
        self.promp = ProMP(n_basis=n_basis)
        self.weights = self.promp.fit(self.trajectories)
        self.n_steps = int(torch.tensor([d.shape[0] for d in self.trajectories]).median())

    @classmethod
    def from_task(cls, task: Task, demos, n_basis: int = 11) -> "DemoSet":
        """Demonstrations scored by ``task.reward``."""
        trajectories = _as_demo_list(demos, "demos")
        return cls(trajectories, [float(task.reward(d)) for d in trajectories], n_basis)

    def __len__(self) -> int:
        return len(self.trajectories)

    def seed_indices(self, n_seed: int, seed: int) -> torch.Tensor:
        """``n_seed`` distinct demo indices drawn at random with ``seed``: the seed rollouts."""
        n_seed = check_positive_int(n_seed, "n_seed", minimum=2)
        if n_seed > len(self):
            raise ValueError(f"n_seed={n_seed} exceeds the number of demos {len(self)}")
        return torch.randperm(len(self), generator=torch.Generator().manual_seed(seed))[:n_seed]
