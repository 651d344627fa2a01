"""Demonstrations with their rewards and ProMP fit: the starting point of every method."""

from __future__ import annotations

import torch

from torchlatent._checks import as_tensor
from torchlatent.primitives.promp import ProMP, as_demo_list

__all__ = ["DemoSet", "as_demo_list"]


class DemoSet:
    """Demonstrations with their rewards and ProMP fit.

    Args:
        demos: (N, T, r) demonstrations, or a sequence of (T_n, r).
        rewards: (N,) their rewards.
        n_basis: basis functions per DoF of the ProMP.

    Attributes:
        trajectories: the N (T_n, r) demonstrations.
        rewards: (N,) their rewards.
        promp: ProMP fitted to them.
        weights: (N, D) their ProMP weights.
        n_steps: time steps of commanded trajectories (the median demo length).
    """

    def __init__(self, demos, rewards, n_basis: int = 11):
        self.trajectories = as_demo_list(demos, "demos")
        self.rewards = as_tensor(rewards, "rewards", ndim=1)
        if self.rewards.shape[0] != len(self.trajectories):
            raise ValueError(f"rewards has {self.rewards.shape[0]} entries for {len(self.trajectories)} demos")
        self.promp = ProMP(n_basis=n_basis)
        self.weights = self.promp.fit(self.trajectories)
        self.n_steps = int(torch.tensor([d.shape[0] for d in self.trajectories]).median())

    @classmethod
    def from_task(cls, task, demos, n_basis: int = 11) -> "DemoSet":
        """Demonstrations scored by ``task.reward``."""
        trajectories = as_demo_list(demos, "demos")
        return cls(trajectories, [float(task.reward(d)) for d in trajectories], n_basis)

    def __len__(self) -> int:
        return len(self.trajectories)
