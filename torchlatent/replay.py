"""Resuming interrupted runs by replaying the rollouts they already executed."""

from __future__ import annotations

import torch

from .task import Rollout, Task


class ReplayMismatchError(ValueError):
    """A resumed run asked for a different trajectory than the one recorded."""


class ReplayTask:
    """A task that answers the first rollouts from a record, then executes for real.

    Every method in torchlatent is deterministic for a given seed, so re-running it against a
    ``ReplayTask`` makes exactly the requests of the interrupted run: those already executed are
    answered from ``recorded`` (each commanded trajectory is checked against the recorded one)
    and the run goes on from the first rollout that was never executed.

    Args:
        task: the real task.
        recorded: (commanded trajectory (T, r), Rollout) pairs in execution order.
        atol: tolerance of the commanded-trajectory check, in trajectory units.
    """

    def __init__(self, task: Task, recorded: list[tuple[torch.Tensor, Rollout]], atol: float = 1e-6):
        self.task, self.recorded, self.atol = task, list(recorded), atol
        self.n_replayed = 0

    def reward(self, trajectory) -> float:
        return self.task.reward(trajectory)

    def rollout(self, trajectory) -> Rollout:
        k = self.n_replayed
        if k < len(self.recorded):
            commanded, rollout = self.recorded[k]
            trajectory = torch.as_tensor(trajectory, dtype=torch.float64)
            if commanded.shape != trajectory.shape or not torch.allclose(commanded, trajectory, atol=self.atol):
                raise ReplayMismatchError(
                    f"resume: rollout {k} commands a different trajectory than the recorded run "
                    "(was the config or the code changed?)"
                )
            self.n_replayed += 1
            return rollout
        return self.task.rollout(trajectory)

    @property
    def replaying(self) -> bool:
        """True while recorded rollouts remain to be served."""
        return self.n_replayed < len(self.recorded)

    def __getattr__(self, name):
        return getattr(self.task, name)
