"""Human-like demonstration motions: minimum-jerk segments through via-points.

A minimum-jerk segment from a to b over normalised time u in [0, 1] is
a + (b - a)(10u^3 - 15u^4 + 6u^5) (Flash & Hogan 1985): zero velocity and acceleration at both ends.
"""

from __future__ import annotations

import torch

from torchlatent._checks import DTYPE


def min_jerk(u: torch.Tensor) -> torch.Tensor:
    """Minimum-jerk position profile on u in [0, 1]: (...,) -> (...,)."""
    u = u.clamp(0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def via_point_path(points: torch.Tensor, times: torch.Tensor, n_steps: int) -> torch.Tensor:
    """Chain of minimum-jerk segments through ``points`` (K, r) reached at ``times`` (K,).

    ``times`` increase from 0 to 1; the path rests at every via-point.

    Returns:
        (n_steps, r) path sampled on n_steps uniformly spaced times in [0, 1].
    """
    t = torch.linspace(0.0, 1.0, n_steps, dtype=DTYPE)
    path = points[0].expand(n_steps, -1).clone()
    for k in range(1, points.shape[0]):
        u = (t - times[k - 1]) / (times[k] - times[k - 1])
        path = path + min_jerk(u)[:, None] * (points[k] - points[k - 1])
    return path


def smooth_bump(n_steps: int, centre: float, width: float) -> torch.Tensor:
    """Gaussian bump exp(-(t - centre)^2 / (2 width^2)) on [0, 1], scaled to vanish at both ends."""
    t = torch.linspace(0.0, 1.0, n_steps, dtype=DTYPE)
    return torch.exp(-0.5 * ((t - centre) / width) ** 2) * torch.sin(torch.pi * t)
