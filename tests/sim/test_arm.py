"""Arms from MJCF files: the shipped Panda, user files with awkward features, bad files."""

import hashlib
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

from torchlatent.cli.config import ConfigError, load_config
from torchlatent.cli.runner import make_task
from torchlatent.sim.arm import WAM_KD, WAM_KP, Arm
from torchlatent.sim.execute import JointExecutor
from torchlatent.sim.ik import UnreachableError
from torchlatent.sim.model import ASSETS
from torchlatent.tasks import FeedingTask
from torchlatent.tasks.motion import via_point_path

DTYPE = torch.float64


def mujoco_position(model, q, ee="ee"):
    """MuJoCo's position of site (or body) ``ee`` at joint positions q (N, nq): (N, 3)."""
    import mujoco  # after torchlatent.sim, which selects the offscreen GL backend

    data = mujoco.MjData(model)
    out = []
    for row in np.asarray(q):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, ee)
        out.append((data.site_xpos[site] if site >= 0 else data.body(ee).xpos).copy())
    return torch.tensor(np.array(out))


def random_configurations(arm, n=100, seed=0):
    lo, hi = arm.joint_limits
    lo, hi = torch.clamp(lo, min=-np.pi), torch.clamp(hi, max=np.pi)  # unlimited joints: one turn
    g = torch.Generator().manual_seed(seed)
    return lo + (hi - lo) * torch.rand(n, len(arm.joint_names), generator=g, dtype=DTYPE)


def feeding_path(n_steps=150):
    points = torch.tensor([[0.35, -0.35, 0.30], [0.5, 0.1, 0.02], [0.3, 0.48, 0.37]], dtype=DTYPE)
    return via_point_path(points, torch.tensor([0.0, 0.5, 1.0], dtype=DTYPE), n_steps)


@pytest.fixture(scope="module")
def panda():
    return Arm.panda()


@pytest.fixture(scope="module")
def panda_task():
    return FeedingTask(robot="panda")


# --- the Panda -------------------------------------------------------------------------------

def test_panda_fk_and_jacobian_match_mujoco(panda):
    import mujoco

    q = random_configurations(panda)
    assert (panda.fk(q) - mujoco_position(panda.model, q)).abs().max() < 1e-6
    data, jac = mujoco.MjData(panda.model), np.zeros((3, panda.model.nv))
    J = panda.jacobian(q[:20])
    for row, J_row in zip(q[:20].numpy(), J):
        data.qpos[:] = row
        mujoco.mj_kinematics(panda.model, data)
        mujoco.mj_comPos(panda.model, data)
        mujoco.mj_jacSite(panda.model, data, jac, None, panda.model.site("ee").id)
        assert np.abs(J_row.numpy() - jac).max() < 1e-6


def test_panda_joints_limits_and_held_fingers(panda):
    assert panda.joint_names == tuple(f"joint{i}" for i in range(1, 8))
    assert panda.model.nq == 7  # the finger slides are held fixed (removed from the execution model)
    assert panda.joint_limits[:, 3].tolist() == [-3.0718, -0.4]
    assert panda.torque_limits[1].tolist() == [87.0] * 4 + [12.0] * 3  # from the position actuators' forcerange


def test_panda_ik_then_fk_reproduces_a_feeding_path(panda):
    path = feeding_path()
    result = panda.ik(path)
    assert result.reachable.all()
    assert (panda.fk(result.q) - path).norm(dim=-1).max() < 1e-3
    assert ((result.q >= panda.joint_limits[0]) & (result.q <= panda.joint_limits[1])).all()
    assert (result.q[1:] - result.q[:-1]).abs().max() < 0.1


def test_panda_tracks_a_feeding_path(panda_task):
    rollout = panda_task.rollout(feeding_path())
    assert not rollout.info["diverged"]
    assert rollout.info["tracking_error_m"] < 5e-3


def test_panda_shipped_demos_track_and_spread(panda_task):
    demos = panda_task.load_demonstrations()
    assert demos.shape == (50, 150, 3)
    distances = torch.tensor([panda_task.distance(d) for d in demos])
    assert distances.min() > 0.01 and distances.max() - distances.min() > 0.08
    assert panda_task.rollout(demos[0]).info["tracking_error_m"] < 5e-3


def test_panda_unreachable_targets_name_the_point(panda):
    with pytest.raises(UnreachableError, match=r"at \(2\.000, 0\.000, 0\.300\)"):
        panda.ik(torch.tensor([[2.0, 0.0, 0.3]], dtype=DTYPE), strict=True)
    with pytest.raises(ValueError, match=r"bowl \[3.0, 0.0, 0.0\] is out of the arm's reach"):
        FeedingTask(robot="panda", bowl=(3.0, 0.0, 0.0))


def test_panda_diverging_simulation_gives_the_penalty(panda_task, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    task = FeedingTask(robot="panda")
    task.model.actuator_ctrlrange[:] = [-1e12, 1e12]
    task.arm.executor = JointExecutor(task.model, np.full(7, 1e10), np.full(7, 1e8), np.tile([-1e12, 1e12], (7, 1)))
    with pytest.warns(RuntimeWarning, match="diverged"):
        rollout = task.rollout(feeding_path())
    assert rollout.reward == -1.0 and rollout.info["diverged"]


def test_wam_keeps_libbarrett_gains():
    arm = Arm.wam()
    assert arm.executor.kp.tolist() == list(WAM_KP) and arm.executor.kd.tolist() == list(WAM_KD)
    assert arm.q_rest.tolist() == [0.3, 0.9, 0.0, 1.9, 0.0, 0.5, 0.0]


@pytest.mark.skipif(importlib.util.find_spec("gymnasium_robotics") is None,
                    reason='needs the panda extra: pip install "torchlatent[panda]"')
def test_panda_files_match_gymnasium_robotics(tmp_path):
    """Meshes are verbatim copies; panda.xml keeps the source's kinematics, limits and inertia."""
    import gymnasium_robotics
    import mujoco

    source = Path(gymnasium_robotics.__file__).parent / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    ours = ASSETS / "panda" / "assets"
    for mesh in sorted(ours.glob("*/*.stl")):
        digest = hashlib.sha256((source / "meshes" / mesh.parent.name / mesh.name).read_bytes()).hexdigest()
        assert hashlib.sha256(mesh.read_bytes()).hexdigest() == digest, mesh
    wrapper = tmp_path / "upstream.xml"
    wrapper.write_text(f"""<mujoco><include file="{source / 'assets.xml'}"/>
        <compiler meshdir="{source / 'meshes'}" inertiafromgeom="auto" inertiagrouprange="3 5"/>
        <worldbody><include file="{source / 'chain.xml'}"/></worldbody></mujoco>""")
    upstream = mujoco.MjModel.from_xml_path(str(wrapper))
    model = mujoco.MjModel.from_xml_path(str(ASSETS / "panda" / "panda.xml"))
    assert upstream.nbody == model.nbody and upstream.njnt == model.njnt
    for field in ("body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "jnt_range", "jnt_axis"):
        np.testing.assert_allclose(getattr(model, field), getattr(upstream, field), atol=1e-12, err_msg=field)


# --- user files -------------------------------------------------------------------------------

MESH = ASSETS / "panda" / "assets" / "visual" / "link1.stl"

# A kinematics-only arm (no actuators) with what real files contain: a continuous joint, a joint
# whose pos and ref are not zero, two hinges in one body, a mesh geom, a floating object, and a
# two-finger gripper coupled by a tendon and an equality constraint, driven by a position actuator.
USER_ARM = f"""
<mujoco model="user_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <asset><mesh name="shell" file="{MESH}" scale="0.3 0.3 0.3"/></asset>
  <default><geom contype="0" conaffinity="0"/><joint damping="0.5" armature="0.01"/></default>
  <worldbody>
    <body name="object" pos="1 1 0"><freejoint/><geom type="box" size="0.05 0.05 0.05"/></body>
    <body name="base" pos="0.1 0 0.2">
      <geom type="mesh" mesh="shell" mass="1"/>
      <body name="upper" pos="0 0 0.1">
        <joint name="yaw" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.03" mass="1"/>
        <body name="elbow_link" pos="0 0 0.3" euler="0.3 0 0">
          <joint name="pitch" axis="0 1 0" pos="0 0 0.05" ref="0.4" range="-1.5 2.0"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.025" mass="0.8"/>
          <body name="wrist" pos="0.3 0 0">
            <joint name="wrist_x" axis="1 0 0" range="-1 1"/>
            <joint name="wrist_y" axis="0 1 0" range="-1 1" pos="0.02 0 0"/>
            <geom type="box" size="0.03 0.03 0.03" mass="0.3"/>
            <site name="tip" pos="0.1 0 0.02"/>
            <body name="finger_l" pos="0.05 0.02 0"><joint name="fl" type="slide" axis="0 1 0" range="0 0.03"/>
              <geom type="box" size="0.01 0.005 0.02" mass="0.02"/></body>
            <body name="finger_r" pos="0.05 -0.02 0"><joint name="fr" type="slide" axis="0 -1 0" range="0 0.03"/>
              <geom type="box" size="0.01 0.005 0.02" mass="0.02"/></body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="grip"><joint joint="fl" coef="0.5"/><joint joint="fr" coef="0.5"/></fixed></tendon>
  <equality><joint joint1="fl" joint2="fr"/></equality>
  <actuator><position name="gripper" tendon="grip" kp="100" forcerange="-10 10" ctrlrange="0 0.03"/></actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def user_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("arm") / "user_arm.xml"
    path.write_text(USER_ARM)
    return path


def test_user_arm_loads_and_its_kinematics_match_mujoco(user_file):
    arm = Arm.from_mjcf(user_file, "tip")
    assert arm.joint_names == ("yaw", "pitch", "wrist_x", "wrist_y")
    assert arm.model.nq == 4 and arm.model.nu == 4  # object and fingers held, one torque motor per joint
    assert arm.joint_limits[:, 0].tolist() == [-np.inf, np.inf]  # continuous yaw
    assert arm.torque_limits.isinf().all()  # nothing bounds them in the file
    q = random_configurations(arm)
    assert (arm.fk(q) - mujoco_position(arm.model, q, "tip")).abs().max() < 1e-6
    eps = 1e-6
    for j in range(4):
        dq = torch.zeros(4, dtype=DTYPE)
        dq[j] = eps
        fd = (arm.fk(q[:5] + dq) - arm.fk(q[:5] - dq)) / (2 * eps)
        assert (fd - arm.jacobian(q[:5])[..., j]).abs().max() < 1e-6


def test_user_arm_body_ee_and_named_joints(user_file):
    arm = Arm.from_mjcf(user_file, "elbow_link", joints=["pitch"])
    assert arm.joint_names == ("pitch",) and arm.model.nq == 1
    q = random_configurations(arm, 20)
    assert (arm.fk(q) - mujoco_position(arm.model, q, "elbow_link")).abs().max() < 1e-6


def test_user_arm_tracks_with_scaled_gains(user_file):
    arm = Arm.from_mjcf(user_file, "tip")
    start = arm.fk(arm.q_rest)
    path = start + torch.linspace(0, 1, 100, dtype=DTYPE)[:, None] * torch.tensor([-0.05, 0.05, 0.05], dtype=DTYPE)
    ik = arm.ik(path)
    assert ik.reachable.all()
    execution = arm.execute(ik.q.numpy(), duration=2.0)
    assert not execution.diverged
    assert (arm.fk(torch.from_numpy(execution.q)) - path).norm(dim=-1).max() < 5e-3


def test_user_file_errors_name_the_problem(user_file, tmp_path):
    with pytest.raises(ValueError, match=r"ee 'hand' is neither a site nor a body of user_arm.xml; sites: \['tip'\]"):
        Arm.from_mjcf(user_file, "hand")
    with pytest.raises(ValueError, match="no hinge joint on the chain"):
        Arm.from_mjcf(user_file, "base")
    with pytest.raises(ValueError, match="not hinges or slides"):
        Arm.from_mjcf(user_file, "object")
    with pytest.raises(ValueError, match=r"joints \['fl'\] are not on the chain .* joints on it: \['yaw'"):
        Arm.from_mjcf(user_file, "tip", joints=["yaw", "fl"])
    with pytest.raises(ValueError, match="kp must have shape"):
        Arm.from_mjcf(user_file, "tip", kp=[1.0, 2.0])
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body><joint/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="broken.xml does not compile"):
        Arm.from_mjcf(broken, "tip")
    with pytest.raises(ValueError, match="is not an MJCF file"):
        Arm.from_mjcf(tmp_path / "missing.xml", "tip")


def test_feeding_on_a_user_scene_needs_its_sites(user_file):
    with pytest.raises(ValueError, match=r"a feeding scene needs a body 'bowl' and the sites"):
        FeedingTask(robot=str(user_file), ee="tip")


def test_feeding_on_a_scene_file(tmp_path):
    scene = tmp_path / "my_scene.xml"
    scene.write_text((ASSETS / "wam" / "scene.xml").read_text()
                     .replace('file="wam.xml"', f'file="{ASSETS / "wam" / "wam.xml"}"')
                     .replace('file="../feeding/objects.xml"', f'file="{ASSETS / "feeding" / "objects.xml"}"'))
    task = FeedingTask(robot=str(scene), ee="flange")
    assert task.arm.ee == "flange" and task.arm.q_rest.tolist() == [0.3, 0.9, 0.0, 1.9, 0.0, 0.5, 0.0]
    with pytest.raises(ValueError, match="has no shipped demonstrations"):
        task.load_demonstrations()


# --- config ---------------------------------------------------------------------------------

def test_config_robot_and_ee(tmp_path):
    config = load_config(Path(__file__).parents[2] / "experiments" / "configs" / "feeding_panda.yaml")
    assert config["task"]["robot"] == "panda"
    task = make_task(config)
    assert task.arm.joint_names[0] == "joint1"
    with pytest.raises(ConfigError, match="task.robot"):
        load_config(None, ["task.robot=ur5"])
    with pytest.raises(ConfigError, match="task.robot"):
        load_config(None, [f"task.robot={tmp_path / 'missing.xml'}"])
    with pytest.raises(ConfigError, match="task.ee"):
        load_config(None, ["task.robot=wam", "task.ee=flange"])
