"""The interface between the learning loop and the world it acts in."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch


@dataclass
class Rollout:
    """One execution of a trajectory.

    Attributes:
        executed: (T, r) trajectory the system actually followed.
        reward: scalar reward of the execution (higher is better).
        info: task-specific extras (e.g. ``{"distance_m": 0.012}``).
    """

    executed: torch.Tensor
    reward: float
    info: dict | None = None


@runtime_checkable
class Task(Protocol):
    """What the loop needs of a task: rewards of recorded motions and new executions."""

    def reward(self, trajectory: torch.Tensor) -> float:
        """Reward of a recorded (T, r) trajectory, e.g. a demonstration."""
        ...

    def rollout(self, trajectory: torch.Tensor) -> Rollout:
        """Execute a commanded (T, r) trajectory and return what happened."""
        ...
