"""Forward kinematics and Jacobian of an arm's ee with pytorch-kinematics, built from a compiled
MuJoCo model."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytorch_kinematics as pk
import torch
from pytorch_kinematics.transforms import Transform3d
from pytorch_kinematics.transforms.rotation_conversions import axis_and_angle_to_matrix_33

from torchlatent._checks import DTYPE

PK_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute", int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}


class ArmKinematics:
    """Batched, differentiable pose and Jacobian of one site or body.

    The chain runs from the world body through the ancestors of ``ee``; every joint on it must be
    a hinge or a slide (remove or weld the others first). Joint ``pos`` and ``ref`` are honoured
    (pytorch-kinematics' own MJCF reader ignores both). pytorch-kinematics stores the link
    offsets in float32 before the chain is cast to float64: positions agree with MuJoCo to ~1e-7 m.

    Example:
        >>> kin = ArmKinematics(model, "ee")
        >>> p = kin.position(torch.zeros(5, kin.n_joints))       # (5, 3)
        >>> J = kin.jacobian(torch.zeros(5, kin.n_joints))       # (5, 3, n)
    """

    def __init__(self, model: mujoco.MjModel, ee: str):
        self.chain = pk.SerialChain(pk.Chain(_chain_frames(model, ee)), _END).to(dtype=DTYPE)
        self.n_joints = len(self.chain.get_joint_parameter_names())
        self._ee = int(self.chain.get_frame_indices(_END)[0])

    def _flat(self, q) -> tuple[torch.Tensor, tuple]:
        q = torch.as_tensor(q, dtype=DTYPE)
        if q.shape[-1] != self.n_joints:
            raise ValueError(f"q must have last dimension {self.n_joints}, got shape {tuple(q.shape)}")
        return q.reshape(-1, self.n_joints), q.shape[:-1]

    def position(self, q) -> torch.Tensor:
        """ee position (..., 3) of joint positions q (..., n), metres in the world frame."""
        flat, batch = self._flat(q)
        return self.chain.forward_kinematics_tensor(flat)[self._ee][:, :3, 3].reshape(*batch, 3)

    def jacobian(self, q) -> torch.Tensor:
        """Positional Jacobian d ee / d q: (..., 3, n)."""
        flat, batch = self._flat(q)
        return self.chain.jacobian(flat)[:, :3, :].reshape(*batch, 3, self.n_joints)

    def position_and_jacobian(self, q) -> tuple[torch.Tensor, torch.Tensor]:
        """Both from one forward pass: (..., 3) and (..., 3, n)."""
        flat, batch = self._flat(q)
        J, pose = self.chain.jacobian(flat, ret_eef_pose=True)
        return pose[:, :3, 3].reshape(*batch, 3), J[:, :3, :].reshape(*batch, 3, self.n_joints)

    def position_then_jacobian(self, q):
        """ee position (..., 3) of q (..., n), and a function returning the positional Jacobian
        (..., 3, n) from the same forward pass, for loops that may stop before they need it
        (the same numbers as :meth:`position_and_jacobian`)."""
        flat, batch = self._flat(q)
        transforms = self.chain.forward_kinematics_tensor(flat)
        position = transforms[self._ee][:, :3, 3].reshape(*batch, 3)

        def jacobian() -> torch.Tensor:
            J = self.chain.jacobian_tensor(flat, all_transforms=transforms)
            return J[:, :3, :].reshape(*batch, 3, self.n_joints)

        return position, jacobian

    def rotation(self, q) -> torch.Tensor:
        """ee orientation (..., 3, 3): its frame's axes as columns, world frame."""
        flat, batch = self._flat(q)
        return self.chain.forward_kinematics_tensor(flat)[self._ee][:, :3, :3].reshape(*batch, 3, 3)

    def pose_and_jacobian(self, q) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Position (..., 3), orientation (..., 3, 3) and the geometric Jacobian (..., 6, n) (linear
        rows, then angular rows, world frame) from one forward pass."""
        flat, batch = self._flat(q)
        J, pose = self.chain.jacobian(flat, ret_eef_pose=True)
        return (pose[:, :3, 3].reshape(*batch, 3), pose[:, :3, :3].reshape(*batch, 3, 3),
                J.reshape(*batch, 6, self.n_joints))


_END = "__ee__"


def turned_onto(rotation: torch.Tensor, axis: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """``rotation`` (3, 3) turned by the smallest rotation that takes its frame's ``axis`` (3,)
    onto the world ``direction`` (3,), both unit vectors (half a turn about a normal to them if
    they point opposite ways)."""
    current = rotation @ axis
    turn = torch.linalg.cross(current, direction)
    if turn.norm() < 1e-12:  # parallel already, or opposite: half a turn about a normal
        if current @ direction > 0:
            return rotation
        normal = torch.linalg.cross(current, torch.eye(3, dtype=rotation.dtype)[int(current.abs().argmin())])
        return axis_and_angle_to_matrix_33(normal / normal.norm(), torch.tensor(math.pi, dtype=rotation.dtype)) \
            @ rotation
    angle = torch.atan2(turn.norm(), current @ direction)
    return axis_and_angle_to_matrix_33(turn / turn.norm(), angle) @ rotation


def chain_bodies(model: mujoco.MjModel, body: int) -> list[int]:
    """Body ids from the world's first child down to ``body``."""
    ids = []
    while body > 0:
        ids.append(body)
        body = int(model.body_parentid[body])
    return ids[::-1]


def ee_body(model: mujoco.MjModel, ee: str) -> tuple[int, int]:
    """(site id or -1, body id) of ``ee``, a site name or else a body name; (-1, -1) if neither."""
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, ee)
    if site >= 0:
        return site, int(model.site_bodyid[site])
    return -1, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ee)


def _chain_frames(model: mujoco.MjModel, ee: str) -> pk.Frame:
    """pytorch-kinematics frames world -> ... -> ee, each built as its MJCF reader builds it.

    A joint at ``pos`` p with reference ``ref`` moves its body by Trans(p) R(q - ref) Trans(-p):
    its frame carries Trans(p) R(q), and the next frame's offset starts with R(-ref) Trans(-p).
    """
    site, end_body = ee_body(model, ee)
    root = pk.Frame("world", link=pk.Link("world"), joint=pk.Joint())
    parent, undo = root, None  # undo: (4, 4) correction left by the previous joint; None = identity
    for body in chain_bodies(model, end_body):
        name = model.body(body).name or f"body{body}"
        offset = Transform3d(rot=model.body_quat[body], pos=model.body_pos[body])
        first, count = int(model.body_jntadr[body]), int(model.body_jntnum[body])
        if count == 0:
            parent = _child(parent, name, _prefixed(undo, offset), pk.Joint(name + "_fixed_joint"))
            undo = None
        for k, j in enumerate(range(first, first + count)):
            joint = model.joint(j)
            pk_joint = pk.Joint(joint.name, offset=Transform3d(pos=model.jnt_pos[j]), axis=model.jnt_axis[j],
                                joint_type=PK_JOINT_TYPES[int(model.jnt_type[j])], limits=tuple(model.jnt_range[j]))
            link_offset = _prefixed(undo, offset if k == 0 else None)
            parent = _child(parent, name if k == 0 else f"{name}/{joint.name}", link_offset, pk_joint)
            undo = _undo(model, j)
    end_offset = Transform3d(rot=model.site_quat[site], pos=model.site_pos[site]) if site >= 0 else None
    _child(parent, _END, _prefixed(undo, end_offset), pk.Joint())
    return root


def _child(parent: pk.Frame, name: str, offset, joint: pk.Joint) -> pk.Frame:
    frame = pk.Frame(name, link=pk.Link(name, offset=offset), joint=joint)
    parent.children = parent.children + [frame]
    return frame


def _prefixed(undo, offset):
    """The offset ``undo @ offset`` (None stands for the identity)."""
    if undo is None:
        return offset
    matrix = undo if offset is None else undo @ offset.get_matrix()[0].double().numpy()
    return Transform3d(matrix=torch.tensor(matrix, dtype=torch.float32))


def _undo(model: mujoco.MjModel, j: int):
    """R(-ref) Trans(-pos) of joint j (a translation by -ref along the axis for a slide); None if
    both are zero."""
    axis, pos = model.jnt_axis[j], model.jnt_pos[j]
    ref = float(model.qpos0[model.jnt_qposadr[j]])
    if ref == 0 and not pos.any():
        return None
    undo = np.eye(4)
    undo[:3, 3] = -pos
    if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_SLIDE):
        undo[:3, 3] -= ref * axis
        return undo
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(4)
    R[:3, :3] = np.eye(3) - np.sin(ref) * K + (1 - np.cos(ref)) * K @ K  # Rodrigues, angle -ref
    return R @ undo
