"""A serial arm in a MuJoCo scene: kinematics, inverse kinematics and execution, from its MJCF."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import torch

from torchlatent._checks import DTYPE, as_tensor
from torchlatent.sim.execute import Execution, JointExecutor
from torchlatent.sim.ik import IKResult, solve_ik
from torchlatent.sim.kinematics import ArmKinematics, chain_bodies, ee_body
from torchlatent.sim.model import PANDA_SCENE_XML, WAM_SCENE_XML, execution_model, load_model, torque_limits

ARM_JOINT_TYPES = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
# Scaled PD gains: each joint a critically damped 10 Hz system about the rest posture.
PD_BANDWIDTH_HZ = 10.0
# libbarrett's joint-position gains of the WAM (assets/wam/README.md).
WAM_KP = (900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0)
WAM_KD = (10.0, 20.0, 5.0, 2.0, 0.5, 0.5, 0.05)


class Arm:
    """An arm whose ee is one site or body of an MJCF model, and the scene around it.

    ``fk`` and ``jacobian`` are pytorch-kinematics' (float64, batched, checked against MuJoCo);
    ``ik`` follows an ee path within the joint limits without jumps (:mod:`torchlatent.sim.ik`),
    optionally with orientation targets; ``execute`` tracks a joint
    path in MuJoCo with PD + inverse dynamics. Only the arm's joints move in execution: every
    other joint of the file (fingers, objects) is held at its reference position.

    Attributes:
        model: the compiled execution model (the file's scene, arm joints only, a torque motor each).
        joint_names: the n arm joints, root to ee.
        joint_limits: (2, n) lower / upper position limits, +-inf for unlimited joints.
        torque_limits: (2, n) motor bounds, +-inf where the file sets none.
        integrator: the file's integrator, which execution uses ("EULER", "RK4", "IMPLICIT",
            "IMPLICITFAST", ...: MuJoCo's mjtIntegrator names).
        q_rest: (n,) preferred posture of IK's null-space pull: the file's keyframe ``rest`` if
            it has one, else the middle of the limits (0 for unlimited joints).

    Example:
        >>> arm = Arm.from_mjcf("my_scene.xml", ee="tool_tip")
        >>> p = arm.fk(torch.zeros(10, len(arm.joint_names)))      # (10, 3)
        >>> q = arm.ik(path).q                                      # path (T, 3) -> (T, n)
        >>> arm.execute(q.numpy(), duration=3.0).q                  # measured (T, n)
    """

    def __init__(self, path, ee: str, joints, kp, kd, q_rest):
        path = Path(path)
        source = load_model(path)
        _, body = ee_body(source, ee)
        if body < 0:
            sites = [source.site(i).name for i in range(source.nsite)]
            bodies = [source.body(i).name for i in range(1, source.nbody)]
            raise ValueError(f"ee {ee!r} is neither a site nor a body of {path.name}; sites: {sites}, bodies: {bodies}")
        ids = _arm_joints(source, body, ee, joints)
        self.ee = ee
        self.joint_names = tuple(source.joint(j).name for j in ids)
        n = len(ids)
        self.joint_limits = torch.tensor(np.where(source.jnt_limited[ids, None], source.jnt_range[ids],
                                                  [-np.inf, np.inf]).T, dtype=DTYPE)
        limits = torque_limits(source, ids)
        self.torque_limits = torch.tensor(limits.T, dtype=DTYPE)
        self.model = execution_model(path, self.joint_names, limits)
        self.kinematics = ArmKinematics(self.model, ee)
        self.integrator = mujoco.mjtIntegrator(int(self.model.opt.integrator)).name.removeprefix("mjINT_")
        self.q_rest = _vector(q_rest, "q_rest", n) if q_rest is not None else self._default_rest(source, ids)
        if kp is None or kd is None:
            kp_scaled, kd_scaled = self._scaled_gains()
            kp = kp_scaled if kp is None else kp
            kd = kd_scaled if kd is None else kd
        self.executor = JointExecutor(self.model, _vector(kp, "kp", n).numpy(), _vector(kd, "kd", n).numpy(), limits)

    @classmethod
    def from_mjcf(cls, path, ee: str, joints=None, *, kp=None, kd=None, q_rest=None) -> Arm:
        """The arm of an MJCF file whose ee is the site or body named ``ee``.

        Args:
            joints: names of the arm joints (hinge or slide, on the chain from the world to ee);
                default: every joint on that chain, which must then all be hinges or slides.
            kp, kd: (n,) PD gains; default: scaled from the joint-space inertia at ``q_rest``
                (armature included), a critically damped 10 Hz loop on each joint.
            q_rest: (n,) rest posture of IK.

        Raises:
            ValueError: the file does not compile, ``ee`` is unknown (the message lists the sites
                and bodies), or there is no arm joint on the chain to it.
        """
        return cls(path, ee, joints, kp, kd, q_rest)

    @classmethod
    def wam(cls) -> Arm:
        """The Barrett WAM with its spoon in the feeding scene (assets/wam), libbarrett's gains."""
        return cls(WAM_SCENE_XML, "ee", None, WAM_KP, WAM_KD, None)

    @classmethod
    def panda(cls) -> Arm:
        """The Franka Emika Panda with a spoon in its feeding scene (assets/panda), scaled gains."""
        return cls(PANDA_SCENE_XML, "ee", None, None, None, None)

    def fk(self, q) -> torch.Tensor:
        """ee positions (..., 3), world frame, of joint positions q (..., n)."""
        return self.kinematics.position(q)

    def jacobian(self, q) -> torch.Tensor:
        """Positional Jacobian (..., 3, n) of the ee."""
        return self.kinematics.jacobian(q)

    def rotation(self, q) -> torch.Tensor:
        """ee orientations (..., 3, 3) (the ee frame's axes as columns, world frame) of q (..., n)."""
        return self.kinematics.rotation(q)

    def ik(self, targets, orientations=None, weights=None, *, tolerance: float = 1e-4, strict: bool = False,
           q_start=None, max_joint_step: float = 0.25, **options) -> IKResult:
        """Joint positions (T, n) following the ee path ``targets`` (T, 3), optionally with ee
        ``orientations`` ((T, 3, 3) or (T, 4) quaternions w, x, y, z) and residual ``weights``:
        no joint moves more than ``max_joint_step`` between consecutive points, a point not
        reached within it is reported (``reachable``, ``failure``); see :func:`solve_ik`."""
        return solve_ik(self.kinematics, targets, self.joint_limits, self.q_rest, tolerance=tolerance, strict=strict,
                        orientations=orientations, weights=weights, q_start=q_start, max_joint_step=max_joint_step,
                        **options)

    def execute(self, q_ref, duration: float) -> Execution:
        """Track the joint path ``q_ref`` (T, n) over ``duration`` s in MuJoCo, from rest at q_ref[0]."""
        return self.executor.run(np.asarray(q_ref, float), duration)

    def _default_rest(self, source: mujoco.MjModel, ids: list[int]) -> torch.Tensor:
        key = mujoco.mj_name2id(source, mujoco.mjtObj.mjOBJ_KEY, "rest")
        if key >= 0:
            return torch.tensor(source.key_qpos[key, source.jnt_qposadr[ids]], dtype=DTYPE)
        lo, hi = self.joint_limits
        return torch.where(torch.isfinite(lo) & torch.isfinite(hi), (lo + hi) / 2, torch.zeros_like(lo))

    def _scaled_gains(self) -> tuple[torch.Tensor, torch.Tensor]:
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.q_rest.numpy()
        mujoco.mj_forward(self.model, data)
        column = np.empty(self.model.nv)
        diagonal = []
        for unit in np.eye(self.model.nv):
            mujoco.mj_mulM(self.model, data, column, unit)
            diagonal.append(column @ unit)
        m = torch.tensor(diagonal, dtype=DTYPE)  # joint-space inertia, armature included
        omega = 2 * np.pi * PD_BANDWIDTH_HZ
        return m * omega**2, 2 * m * omega


def _arm_joints(model: mujoco.MjModel, body: int, ee: str, names) -> list[int]:
    """Ids of the arm joints: ``names`` (checked to lie on the chain to ``body``) or all on it."""
    on_chain = [j for b in chain_bodies(model, body) for j in range(model.body_jntadr[b],
                                                                   model.body_jntadr[b] + model.body_jntnum[b])]
    chain_names = [model.joint(j).name for j in on_chain]
    if names is None:
        bad = [model.joint(j).name for j in on_chain if int(model.jnt_type[j]) not in ARM_JOINT_TYPES]
        if bad:
            raise ValueError(f"joints: the chain to ee {ee!r} has joints that are not hinges or slides ({bad}); "
                             "name the arm joints")
        ids = on_chain
    else:
        names = [names] if isinstance(names, str) else list(names)
        missing = [n for n in names if n not in chain_names]
        if missing:
            raise ValueError(f"joints {missing} are not on the chain from the world to ee {ee!r}; "
                             f"joints on it: {chain_names}")
        ids = sorted(on_chain[chain_names.index(n)] for n in names)
        bad = [model.joint(j).name for j in ids if int(model.jnt_type[j]) not in ARM_JOINT_TYPES]
        if bad:
            raise ValueError(f"joints {bad} are not hinge or slide joints")
    if not ids:
        raise ValueError(f"ee {ee!r}: no hinge joint on the chain from the world to it")
    if not all(model.joint(j).name for j in ids):
        raise ValueError(f"joints: the chain to ee {ee!r} has an unnamed joint; name every arm joint in the file")
    return ids


def _vector(value, name: str, n: int) -> torch.Tensor:
    vector = as_tensor(value, name, ndim=1)
    if vector.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {tuple(vector.shape)}")
    return vector
