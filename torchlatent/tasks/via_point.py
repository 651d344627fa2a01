"""A few-demonstration via-point task: pass a point a few millimetres off the demos' mean path.

The demonstrations come from a seeded generator of human-like strokes (:func:`stroke_demos`): a
base shape c(u), u in [0, 1], drawn by each demo with its own timing, size and smooth spatial
deviations,

    z_n(t) = o_n + S_n c(u_n(t)) + sum_k a_nk b_k(t),     u_n(t) = t + alpha_n sin(pi t) / pi,

o_n a small offset, S_n = diag(1 + s_n) a size change per axis, alpha_n in (-0.3, 0.3) a
monotone time warp (u' = 1 + alpha_n cos(pi t) > 0), b_k smooth bumps vanishing at both ends.

The via-point v lies ``via_offset`` metres off the demos' mean path mu(t) at phase ``via_phase``,
perpendicular to the path (in 3-D: perpendicular to the tangent, towards +z as far as possible).
The reward of an executed (T, r) path is minus the squared closest distance of the path to v,

    R = -min_t ||z(t) - v||^2     (metres^2; metric ``distance_m`` = sqrt(-R)),

and the executor follows the commanded path with an optional first-order lag (in steps, as
:class:`torchlatent.tasks.PointReachTask`).

Example:
    >>> task = ViaPointTask(shape="arc", n_demos=7, demo_seed=11, via_phase=0.3, via_offset=0.005)
    >>> demos = task.demonstrations()        # (7, 100, 2), the set v was placed against
    >>> task.rollout(demos[0]).info["distance_m"]
"""

from __future__ import annotations

import math

import torch

from torchlatent._checks import DTYPE, as_trajectory, check_positive_int
from torchlatent.tasks.base import Rollout
from torchlatent.tasks.motion import smooth_bump

# Base shapes c(u): (n_steps,) phase -> (n_steps, 3) metres (the third column is used in 3-D).
SHAPES = {
    "arc": lambda u: torch.stack([0.10 * u, 0.04 * torch.sin(math.pi * u), 0.02 * torch.sin(math.pi * u)], -1),
    "s-curve": lambda u: torch.stack([0.10 * u, 0.03 * torch.sin(2 * math.pi * u), 0.015 * u], -1),
    "loop": lambda u: torch.stack([0.08 * u - 0.025 * torch.sin(2 * math.pi * u),
                                   0.025 * (1 - torch.cos(2 * math.pi * u)), 0.01 * torch.sin(math.pi * u)], -1),
    "wave": lambda u: torch.stack([0.10 * u, 0.02 * torch.sin(3 * math.pi * u), 0.01 * torch.cos(math.pi * u)], -1),
    "hook": lambda u: torch.stack([0.06 * torch.sin(0.75 * math.pi * u), 0.08 * u ** 2,
                                   0.01 * u], -1),
}


def stroke_demos(shape: str, n: int, seed: int, n_steps: int = 100, n_dof: int = 2) -> torch.Tensor:
    """n demonstrations (n, n_steps, n_dof) of ``shape`` (a key of SHAPES), seeded.

    Each demo: offset o ~ U(-3, 3) mm per axis, size change s ~ U(-8, 8) % per axis, time warp
    alpha ~ U(-0.3, 0.3), and two smooth bumps per axis of amplitude U(-5, 5) mm, centred at
    U(0.2, 0.8) with width U(0.08, 0.2).
    """
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {sorted(SHAPES)}, got {shape!r}")
    n = check_positive_int(n, "n")
    n_steps = check_positive_int(n_steps, "n_steps", minimum=10)
    if n_dof not in (2, 3):
        raise ValueError(f"n_dof must be 2 or 3, got {n_dof!r}")
    g = torch.Generator().manual_seed(int(seed))
    uniform = lambda low, high, *size: low + (high - low) * torch.rand(*size, dtype=DTYPE, generator=g)
    t = torch.linspace(0.0, 1.0, n_steps, dtype=DTYPE)
    demos = []
    for _ in range(n):
        alpha = float(uniform(-0.3, 0.3, 1))
        u = t + alpha * torch.sin(math.pi * t) / math.pi
        path = uniform(-0.003, 0.003, 3) + (1 + uniform(-0.08, 0.08, 3)) * SHAPES[shape](u)
        for axis in range(3):
            for _ in range(2):
                amplitude, centre, width = float(uniform(-0.005, 0.005, 1)), float(uniform(0.2, 0.8, 1)), \
                    float(uniform(0.08, 0.2, 1))
                path[:, axis] += amplitude * smooth_bump(n_steps, centre, width)
        demos.append(path[:, :n_dof])
    return torch.stack(demos)


def closest_distance(path: torch.Tensor, point: torch.Tensor) -> float:
    """min_t ||path_t - point|| of a (T, r) path, metres."""
    return float((path - point).norm(dim=-1).min())


class ViaPointTask:
    """Pass a via-point off the mean of a few stroke demonstrations (module docstring).

    Args:
        shape: base shape of the demos (``arc``, ``s-curve``, ``loop``, ``wave``, ``hook``).
        n_dof: 2 (planar) or 3.
        n_demos, demo_seed: the demonstration set the via-point is placed against.
        via_phase: phase in (0, 1) of the mean path where the via-point lies beside it.
        via_offset: its distance from the mean path, metres (> 0).
        n_steps: time steps of a demonstration.
        lag: first-order tracking lag of the executor, in steps (0: exact tracking).

    Attributes:
        via_point: (r,) the point, metres.
    """

    metric_names = ("distance_m",)
    goals = {"1mm": ("distance_m", 1e-3), "0.2mm": ("distance_m", 2e-4)}

    def __init__(self, shape: str = "arc", n_dof: int = 2, n_demos: int = 7, demo_seed: int = 0,
                 via_phase: float = 0.4, via_offset: float = 0.005, n_steps: int = 100, lag: float = 0.0):
        if not 0 < via_phase < 1:
            raise ValueError(f"via_phase must lie in (0, 1), got {via_phase!r}")
        if not 0 < via_offset < float("inf"):
            raise ValueError(f"via_offset must be a positive number of metres, got {via_offset!r}")
        if not 0 <= lag < float("inf"):
            raise ValueError(f"lag must be a number >= 0, got {lag!r}")
        self.shape, self.n_dof = shape, n_dof
        self.n_demos, self.demo_seed, self.n_steps = n_demos, int(demo_seed), n_steps
        self.lag = float(lag)
        demos = self.demonstrations()
        mean = demos.mean(0)
        k = round(via_phase * (n_steps - 1))
        tangent = mean[min(k + 1, n_steps - 1)] - mean[max(k - 1, 0)]
        tangent = tangent / tangent.norm()
        if n_dof == 2:
            normal = torch.stack([-tangent[1], tangent[0]])
        else:
            up = torch.tensor([0.0, 0.0, 1.0], dtype=DTYPE)
            normal = up - (up @ tangent) * tangent
            if normal.norm() < 1e-6:
                normal = torch.tensor([0.0, 1.0, 0.0], dtype=DTYPE) - tangent[1] * tangent
            normal = normal / normal.norm()
        self.via_phase, self.via_offset = float(via_phase), float(via_offset)
        self.via_point = mean[k] + via_offset * normal

    def demonstrations(self, n: int | None = None, seed: int | None = None) -> torch.Tensor:
        """(n, n_steps, r) demos of the generator (default: the task's own set)."""
        return stroke_demos(self.shape, self.n_demos if n is None else n, self.demo_seed if seed is None else seed,
                            self.n_steps, self.n_dof)

    def execute(self, trajectory) -> torch.Tensor:
        """(T, r) commanded -> (T, r) executed (first-order lag of ``lag`` steps)."""
        path = as_trajectory(trajectory, self.n_dof)
        if self.lag == 0:
            return path.clone()
        alpha = 1.0 / (1.0 + self.lag)
        executed = [path[0]]
        for point in path[1:]:
            executed.append(executed[-1] + alpha * (point - executed[-1]))
        return torch.stack(executed)

    def reward(self, trajectory) -> float:
        """-min_t ||z_t - v||^2 of a recorded (T, r) path."""
        return -closest_distance(as_trajectory(trajectory, self.n_dof), self.via_point) ** 2

    def metrics(self, trajectory, reward: float) -> dict:
        """``distance_m`` of a recorded path of reward ``reward``."""
        return {"distance_m": math.sqrt(max(-float(reward), 0.0))}

    def rollout(self, trajectory) -> Rollout:
        """Execute and score a commanded path."""
        executed = self.execute(trajectory)
        distance = closest_distance(executed, self.via_point)
        return Rollout(executed=executed, reward=-distance**2, info={"distance_m": distance})
