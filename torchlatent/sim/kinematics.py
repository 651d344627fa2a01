"""End-effector kinematics of the WAM with pytorch-kinematics, built from the shipped MJCF."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytorch_kinematics as pk
import pytorch_kinematics.mjcf as pk_mjcf
import torch

from .._checks import DTYPE
from .model import EE_SITE, WAM_XML

# pytorch-kinematics keys its joint-type table by mujoco enum members, which recent mujoco
# releases no longer compare equal to the int32 joint types of a compiled model: key it by int.
pk_mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in pk_mjcf.JOINT_TYPE_MAP.items()}


class WamKinematics:
    """Batched, differentiable forward kinematics and Jacobian of the ``ee`` site.

    The chain is read from ``wam.xml``; its world frame is the robot base frame, the frame of
    the feeding scene. Kept joint ``pos`` = 0 and ``ref`` = 0 in the MJCF: pytorch-kinematics
    ignores both.

    Example:
        >>> kin = WamKinematics()
        >>> p = kin.position(torch.zeros(5, 7))       # (5, 3)
        >>> J = kin.jacobian(torch.zeros(5, 7))       # (5, 3, 7)
    """

    def __init__(self, xml_path: Path = WAM_XML, end_frame: str = EE_SITE):
        xml = Path(xml_path).read_text()
        self.chain = pk.build_serial_chain_from_mjcf(xml, end_frame).to(dtype=DTYPE)
        self.n_joints = len(self.chain.get_joint_parameter_names())

    def _check(self, q: torch.Tensor) -> torch.Tensor:
        q = torch.as_tensor(q, dtype=DTYPE)
        if q.shape[-1] != self.n_joints:
            raise ValueError(f"q must have last dimension {self.n_joints}, got shape {tuple(q.shape)}")
        return q

    def position(self, q) -> torch.Tensor:
        """ee position (..., 3) of joint angles q (..., 7), metres in the base frame."""
        q = self._check(q)
        flat = q.reshape(-1, self.n_joints)
        matrix = self.chain.forward_kinematics(flat).get_matrix()
        return matrix[:, :3, 3].reshape(*q.shape[:-1], 3)

    def jacobian(self, q) -> torch.Tensor:
        """Positional Jacobian d ee / d q: (..., 3, 7)."""
        q = self._check(q)
        flat = q.reshape(-1, self.n_joints)
        jac = self.chain.jacobian(flat)[:, :3, :]
        return jac.reshape(*q.shape[:-1], 3, self.n_joints)


def mujoco_site_position(model: mujoco.MjModel, q, site: str = EE_SITE) -> torch.Tensor:
    """MuJoCo's ``site_xpos`` of ``site`` for joint angles q (..., 7): (..., 3). For checks."""
    q = torch.as_tensor(q, dtype=DTYPE)
    data = mujoco.MjData(model)
    out = []
    for row in q.reshape(-1, q.shape[-1]):
        data.qpos[: row.shape[0]] = row.numpy()
        mujoco.mj_kinematics(model, data)
        out.append(torch.tensor(data.site(site).xpos, dtype=DTYPE))
    return torch.stack(out).reshape(*q.shape[:-1], 3)
