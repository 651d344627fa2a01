"""The feeding task's reward (paper Eq. 18) and the metrics it is reported by.

R = -||p_low - c||^2 with p_low the lowest (minimum-z) point of the executed end-effector path and
c the bowl centre, metres. The paper plots -log10(-R), which exceeds 4 when p_low lies within
1 cm of c.
"""

from __future__ import annotations

import math

import torch


def lowest_point_reward(path: torch.Tensor, target: torch.Tensor) -> tuple[float, float]:
    """R = -||p_low - target||^2 (Eq. 18) of a (T, 3) path, and the distance ||p_low - target||."""
    lowest = path[path[:, 2].argmin()]
    distance = torch.linalg.vector_norm(lowest - target).item()
    return -(distance**2), distance


def neg_log10_score(reward: float) -> float:
    """-log10(-R), the paper's plotted reward (> 4 means within 1 cm for Eq. 18)."""
    return -math.log10(max(-reward, 1e-300))


class LowestPointMetrics:
    """Metrics of Eq. 18 tasks: the distance of the lowest point (m) and -log10(-R).

    Mixed into a task that defines ``distance(trajectory)``.
    """

    metric_names = ("distance_m", "score")
    goals = {"1cm": ("distance_m", 0.01), "3mm": ("distance_m", 0.003)}

    def metric_label(self, name: str, value: float) -> str:
        """A metric for a person: the distance in centimetres, the score as a number."""
        return f"{100 * value:.2f} cm" if name == "distance_m" else f"{name} {value:.4g}"

    def metrics(self, trajectory, reward: float) -> dict:
        """``distance_m`` of a recorded (T, 3) path and its ``score`` -log10(-R)."""
        return {"distance_m": self.distance(trajectory), "score": neg_log10_score(reward)}
