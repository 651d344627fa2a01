"""Inverse kinematics of Cartesian ee paths by batched damped least squares."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from torchlatent._checks import DTYPE, as_tensor
from torchlatent.sim.kinematics import ArmKinematics


class UnreachableError(ValueError):
    """Raised when points of a path lie outside what the arm can reach."""


@dataclass
class IKResult:
    """Joint solution of a Cartesian path.

    Attributes:
        q: (T, n) joint positions, within the joint limits.
        position: (T, 3) their ee positions, FK(q).
        error: (T,) remaining distance between FK(q) and the targets, metres.
        reachable: (T,) bool, error <= the tolerance.
    """

    q: torch.Tensor
    position: torch.Tensor
    error: torch.Tensor
    reachable: torch.Tensor


def solve_ik(
    kinematics: ArmKinematics,
    targets,
    limits,
    q_rest,
    tolerance: float = 1e-4,
    damping: float = 1e-3,
    null_gain: float = 0.1,
    max_iter: int = 60,
    strict: bool = False,
) -> IKResult:
    """Joint angles whose ee positions reach ``targets`` (T, 3).

    All points are solved together (one batched FK + Jacobian pass per iteration), each started
    from ``q_rest``: dq = J^T (J J^T + damping^2 I)^-1 e + null_gain (I - J^+ J)(q_rest - q),
    then clamped to the limits. The null-space pull towards one posture makes neighbouring path
    points take neighbouring solutions of the redundant arm.

    Args:
        targets: (T, 3) ee positions, metres.
        limits: (2, n) joint limits (+-inf for unlimited joints).
        q_rest: (n,) preferred posture.
        strict: raise :class:`UnreachableError` when a point misses by more than ``tolerance``
            (otherwise the closest posture found is returned and ``reachable`` says where).
    """
    targets = as_tensor(targets, "targets", ndim=2)
    if targets.shape[1] != 3:
        raise ValueError(f"targets must have shape (T, 3), got {tuple(targets.shape)}")
    limits = torch.as_tensor(limits, dtype=DTYPE)
    if limits.dim() != 2 or limits.shape[0] != 2 or limits.isnan().any() or (limits[0] > limits[1]).any():
        raise ValueError(f"limits must be (2, n) lower and upper bounds (+-inf for none), got {limits.tolist()}")
    q_rest = as_tensor(q_rest, "q_rest", ndim=1)
    q = q_rest.expand(targets.shape[0], -1).clone()
    eye3 = torch.eye(3, dtype=DTYPE)
    eye7 = torch.eye(q.shape[1], dtype=DTYPE)
    position, J = kinematics.position_and_jacobian(q)
    for _ in range(max_iter):
        err = targets - position
        if err.norm(dim=-1).max() <= 0.1 * tolerance:
            break
        JJt = J @ J.transpose(-1, -2) + damping**2 * eye3
        J_pinv = J.transpose(-1, -2) @ torch.linalg.solve(JJt, eye3)  # (T, 7, 3)
        dq = (J_pinv @ err.unsqueeze(-1)).squeeze(-1)
        null = eye7 - J_pinv @ J
        dq = dq + null_gain * (null @ (q_rest - q).unsqueeze(-1)).squeeze(-1)
        q = torch.clamp(q + dq, limits[0], limits[1])
        position, J = kinematics.position_and_jacobian(q)
    error = (targets - position).norm(dim=-1)
    reachable = error <= tolerance
    if strict and not reachable.all():
        bad = torch.nonzero(~reachable).flatten().tolist()
        point = ", ".join(f"{v:.3f}" for v in targets[bad[0]].tolist())
        raise UnreachableError(
            f"targets: {len(bad)} point(s) out of reach (first index {bad[0]}, at ({point}); "
            f"{100 * error.max().item():.1f} cm off at worst)"
        )
    return IKResult(q=q, position=position, error=error, reachable=reachable)
