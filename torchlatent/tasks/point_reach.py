"""A simulator-free reaching task with the feeding task's reward (Eq. 18).

The commanded Cartesian path is executed through a tracking-error model: a first-order lag
(the system follows with time constant ``lag`` in steps) plus a constant sag ``sag`` in -z;
``noise`` adds seeded Gaussian jitter per step. The reward is R = -||p_low - target||^2 of the
executed path, p_low its lowest (minimum-z) point.
"""

from __future__ import annotations

import torch

from torchlatent._checks import DTYPE, as_tensor, as_trajectory, check_positive_int
from torchlatent.tasks.base import Rollout
from torchlatent.tasks.feeding_reward import LowestPointMetrics, lowest_point_reward
from torchlatent.tasks.motion import smooth_bump, via_point_path


class PointReachTask(LowestPointMetrics):
    """Reach down to a target point from a start area to an end area.

    Args:
        target: (3,) point the lowest point of the motion should touch, metres.
        lag: first-order tracking lag of the executor, in time steps (0: perfect tracking).
        sag: constant downward offset of the executed path, metres.
        noise: standard deviation of per-step execution noise, metres.
        seed: seed of the execution noise.

    Example:
        >>> task = PointReachTask()
        >>> demos = task.demonstrations(50, seed=0)     # (50, 100, 3)
        >>> task.rollout(demos[0]).reward
    """

    n_dof = 3

    def __init__(self, target=(0.5, 0.0, 0.0), lag: float = 2.0, sag: float = 0.003, noise: float = 0.0, seed: int = 0):
        self.target = as_tensor(target, "target", ndim=1)
        if self.target.shape != (3,):
            raise ValueError(f"target must be (x, y, z), got shape {tuple(self.target.shape)}")
        if lag < 0 or sag < 0 or noise < 0:
            raise ValueError("lag, sag and noise must be >= 0")
        self.lag, self.sag, self.noise = float(lag), float(sag), float(noise)
        self._generator = torch.Generator().manual_seed(int(seed))

    def reward(self, trajectory) -> float:
        """Eq. 18 reward of a recorded (T, 3) path."""
        return lowest_point_reward(as_trajectory(trajectory, 3), self.target)[0]

    def distance(self, trajectory) -> float:
        """Distance of the path's lowest point to the target, metres."""
        return lowest_point_reward(as_trajectory(trajectory, 3), self.target)[1]

    def execute(self, trajectory) -> torch.Tensor:
        """The tracking-error model: (T, 3) commanded -> (T, 3) executed."""
        path = as_trajectory(trajectory, 3)
        alpha = 1.0 / (1.0 + self.lag)
        executed = [path[0]]
        for point in path[1:]:
            executed.append(executed[-1] + alpha * (point - executed[-1]))
        executed = torch.stack(executed)
        executed[:, 2] -= self.sag
        if self.noise > 0:
            executed = executed + self.noise * torch.randn(executed.shape, dtype=DTYPE, generator=self._generator)
        return executed

    def rollout(self, trajectory) -> Rollout:
        """Execute and score a commanded path."""
        executed = self.execute(trajectory)
        reward, distance = lowest_point_reward(executed, self.target)
        return Rollout(executed=executed, reward=reward, info={"distance_m": distance})

    def demonstrations(self, n: int = 50, n_steps: int = 100, seed: int = 0) -> torch.Tensor:
        """Demonstrations that dip to random points around (not at) the target: (n, n_steps, 3).

        Each goes start -> low via-point -> end by minimum-jerk segments with random timing and
        a random lateral bump; the low points scatter up to 15 cm around the target.
        """
        n = check_positive_int(n, "n")
        n_steps = check_positive_int(n_steps, "n_steps", minimum=10)
        g = torch.Generator().manual_seed(int(seed))
        rand = lambda *shape: torch.rand(*shape, dtype=DTYPE, generator=g)
        start = torch.tensor([0.2, -0.3, 0.3], dtype=DTYPE)
        end = torch.tensor([0.3, 0.3, 0.35], dtype=DTYPE)
        demos = []
        for _ in range(n):
            low = self.target + torch.cat([0.3 * rand(2) - 0.15, 0.05 * rand(1) - 0.02])
            points = torch.stack([start + 0.05 * (rand(3) - 0.5), low, end + 0.05 * (rand(3) - 0.5)])
            times = torch.tensor([0.0, 0.35 + 0.3 * rand(1).item(), 1.0], dtype=DTYPE)
            path = via_point_path(points, times, n_steps)
            path[:, 0] += 0.04 * (rand(1).item() - 0.5) * smooth_bump(n_steps, 0.3 + 0.4 * rand(1).item(), 0.15)
            demos.append(path)
        return torch.stack(demos)
