"""Arms no one tuned for: random MJCF chains (torchlatent.testing) and the shipped arms.

For each: FK = MuJoCo at 100 random postures, the Jacobian = finite differences, and IK of 20
random reachable smooth paths (FK of smooth joint paths inside the limits) within 0.1 mm at
>= 99.5 % of the points, all within 1 mm, no joint step above the bound. Two random arms run by
default, eight more under the slow mark.
"""

import numpy as np
import pytest
import torch

from torchlatent.sim import Arm
from torchlatent.testing import random_arm_xml, random_joint_path, write_random_arm

DTYPE = torch.float64
DEFAULT_SEEDS = [0, 1]
SLOW_SEEDS = list(range(2, 10))
ARMS = ([("random", s) for s in DEFAULT_SEEDS]
        + [pytest.param(("random", s), marks=pytest.mark.slow) for s in SLOW_SEEDS]
        + [("wam", None), ("panda", None)])


@pytest.fixture(scope="module", params=ARMS, ids=lambda a: f"{a[0]}{'' if a[1] is None else a[1]}")
def arm(request, tmp_path_factory):
    kind, seed = request.param
    if kind != "random":
        return getattr(Arm, kind)()
    path, ee = write_random_arm(tmp_path_factory.mktemp("arms"), seed)
    return Arm.from_mjcf(path, ee)


def random_postures(arm, n, seed):
    lo, hi = torch.clamp(arm.joint_limits[0], min=-np.pi), torch.clamp(arm.joint_limits[1], max=np.pi)
    g = torch.Generator().manual_seed(seed)
    return lo + (hi - lo) * torch.rand(n, len(arm.joint_names), generator=g, dtype=DTYPE)


def mujoco_pose(arm, q):
    import mujoco

    model, data = arm.model, mujoco.MjData(arm.model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, arm.ee)
    positions, rotations = [], []
    for row in q.numpy():
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        positions.append((data.site_xpos[site] if site >= 0 else data.body(arm.ee).xpos).copy())
        rotations.append((data.site_xmat[site] if site >= 0 else data.body(arm.ee).xmat).reshape(3, 3).copy())
    return torch.tensor(np.array(positions)), torch.tensor(np.array(rotations))


def test_fk_matches_mujoco(arm):
    q = random_postures(arm, 100, seed=1)
    position, rotation = mujoco_pose(arm, q)
    assert (arm.fk(q) - position).abs().max() < 1e-6
    assert (arm.rotation(q) - rotation).abs().max() < 1e-6


def test_jacobian_matches_finite_differences(arm):
    q = random_postures(arm, 10, seed=2)
    _, rotation, J = arm.kinematics.pose_and_jacobian(q)
    eps = 1e-6
    for j in range(q.shape[1]):
        dq = torch.zeros(q.shape[1], dtype=DTYPE)
        dq[j] = eps
        linear = (arm.fk(q + dq) - arm.fk(q - dq)) / (2 * eps)
        dR = (arm.rotation(q + dq) - arm.rotation(q - dq)) / (2 * eps)
        W = dR @ rotation.transpose(-1, -2)  # skew matrix of the angular velocity
        angular = torch.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], dim=-1)
        assert (linear - J[:, :3, j]).abs().max() < 1e-6
        assert (angular - J[:, 3:, j]).abs().max() < 1e-6
    assert torch.equal(arm.jacobian(q), J[:, :3])


def test_ik_follows_random_reachable_paths(arm):
    errors, steps = [], []
    for k in range(20):
        q_path = random_joint_path(arm.joint_limits, 60, seed=100 + k)
        assert (q_path[1:] - q_path[:-1]).abs().max() < 0.25  # the path itself needs no jump
        targets = arm.fk(q_path)
        result = arm.ik(targets)
        errors.append((arm.fk(result.q) - targets).norm(dim=-1))
        steps.append(result.step)
        assert ((result.q >= arm.joint_limits[0]) & (result.q <= arm.joint_limits[1])).all()
        assert torch.equal(result.reachable, result.error <= 1e-4)
    errors, steps = torch.cat(errors), torch.cat(steps)
    assert (errors <= 1e-4).double().mean() >= 0.995
    assert errors.max() <= 1e-3
    assert steps.max() <= 0.25


def test_random_arms_are_repeatable_and_varied(tmp_path):
    assert random_arm_xml(3) == random_arm_xml(3) and random_arm_xml(3) != random_arm_xml(4)
    arms = [Arm.from_mjcf(*write_random_arm(tmp_path, seed)) for seed in range(10)]
    assert {len(a.joint_names) for a in arms} == {5, 6, 7}
    limited = torch.cat([torch.isfinite(a.joint_limits[0]) for a in arms])
    assert limited.any() and not limited.all()  # some joints limited, some continuous
    assert {a.ee for a in arms} == {"tip", "hand"}  # a site or a body as ee
    path = random_joint_path(arms[0].joint_limits, 50, seed=0)
    assert torch.equal(path, random_joint_path(arms[0].joint_limits, 50, seed=0))
    assert path.shape == (50, len(arms[0].joint_names))
