"""IK that follows a path: the batched guess kept where it holds, path following, continuity,
orientation targets, rollouts that IK cannot follow, the feeding task's keep_level, integrators
and `torchlatent demos --robot`."""

import math

import numpy as np
import pytest
import torch

from torchlatent.cli import main
from torchlatent.sim import Arm
from torchlatent.sim.ik import UnreachableError, solve_ik
from torchlatent.sim.model import ASSETS
from torchlatent.tasks import FeedingTask
from torchlatent.testing import random_joint_path, write_random_arm

DTYPE = torch.float64


@pytest.fixture(scope="module")
def wam():
    return Arm.wam()


@pytest.fixture(scope="module", params=["wam", "panda"])
def task(request):
    return FeedingTask(robot=request.param)


def straight_joint_path(arm, n=60, seed=0):
    """FK of a straight joint-space interpolation between two random in-limit postures."""
    lo, hi = torch.clamp(arm.joint_limits[0], min=-math.pi), torch.clamp(arm.joint_limits[1], max=math.pi)
    g = torch.Generator().manual_seed(seed)
    a, b = (lo + (hi - lo) * torch.rand(len(arm.joint_names), generator=g, dtype=DTYPE) for _ in range(2))
    return a + torch.linspace(0, 1, n, dtype=DTYPE)[:, None] * (b - a)


def test_feeding_paths_keep_the_batched_guess(task):
    """Where every point is reached without a jump from the rest posture, nothing is re-solved:
    the shipped feeding results rest on those solutions."""
    demos = task.load_demonstrations()[:5]
    for demo in demos:
        result = task.solve_ik(demo)
        assert result.reachable.all() and not result.resolved.any() and result.failure == ""
        assert result.step.max() < 0.05


def test_a_third_party_arm_follows_a_straight_joint_path(tmp_path):
    """The issue's case: a path that is reachable by construction on an arm with continuous joints,
    every point within tolerance, no jump."""
    path, ee = write_random_arm(tmp_path, 0)
    arm = Arm.from_mjcf(path, ee)
    assert not torch.isfinite(arm.joint_limits).all()  # continuous joints
    for seed in range(5):
        targets = arm.fk(straight_joint_path(arm, seed=seed))
        result = arm.ik(targets)
        assert result.reachable.all(), result.failure
        assert (arm.fk(result.q) - targets).norm(dim=-1).max() <= 1e-4
        assert result.step.max() <= 0.25


def test_a_point_reachable_only_by_a_jump_is_reported(wam):
    near = wam.fk(wam.q_rest)
    far = wam.fk(wam.q_rest + torch.tensor([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=DTYPE))
    targets = torch.stack([near, far])
    result = wam.ik(targets)
    assert result.reachable.tolist() == [True, False]
    assert result.step[1] <= 0.25  # the solution stays within the step bound: no jump
    assert "out of reach (first index 1" in result.failure and "would jump" in result.failure
    with pytest.raises(UnreachableError, match="would jump"):
        wam.ik(targets, strict=True)
    assert wam.ik(targets, max_joint_step=2.0).reachable.all()  # a looser bound allows the move


def test_continuity_bound_holds_on_an_unreachable_stretch(wam):
    path = torch.stack([torch.linspace(0.4, 2.0, 30, dtype=DTYPE), torch.zeros(30, dtype=DTYPE),
                        torch.full((30,), 0.4, dtype=DTYPE)], dim=1)
    result = wam.ik(path, max_joint_step=0.1)
    assert result.reachable[0] and not result.reachable[-1]
    assert result.step.max() <= 0.1 + 1e-12
    assert result.failure.startswith(f"targets: {int((~result.reachable).sum())} point(s) out of reach")


def test_q_start_and_same_seed_same_result(tmp_path):
    arm = Arm.from_mjcf(*write_random_arm(tmp_path, 1))
    q_path = random_joint_path(arm.joint_limits, 40, seed=5)
    targets = arm.fk(q_path)
    first = arm.ik(targets, q_start=q_path[0])
    assert first.reachable.all() and (first.q[0] - q_path[0]).abs().max() < 1e-9  # q_start solves point 0
    again = arm.ik(targets, q_start=q_path[0])
    assert torch.equal(first.q, again.q)


def test_orientation_targets_as_matrices_and_quaternions(wam):
    from pytorch_kinematics.transforms import matrix_to_quaternion  # (imports mujoco: after torchlatent.sim)

    q_path = random_joint_path(wam.joint_limits, 30, seed=3, spread=0.5)
    positions, rotations = wam.fk(q_path), wam.rotation(q_path)
    by_matrix = wam.ik(positions, rotations)
    by_quaternion = wam.ik(positions, matrix_to_quaternion(rotations))
    for result in (by_matrix, by_quaternion):
        assert result.reachable.all(), result.failure
        assert result.error.max() <= 1e-4 and result.orientation_error.max() <= 1e-3
        trace = torch.einsum("tij,tij->t", wam.rotation(result.q), rotations)
        angle = torch.arccos(torch.clamp((trace - 1) / 2, -1, 1))
        assert angle.max() < 2e-3
    assert (by_matrix.q - by_quaternion.q).abs().max() < 1e-4  # the same solutions up to rounding


def test_full_poses_are_followed_where_the_guess_jumps(tmp_path):
    """Position and orientation targets on a random 7-joint arm: path following in 6-D."""
    arm = Arm.from_mjcf(*write_random_arm(tmp_path, 8))
    for seed in (50, 51):
        q_path = random_joint_path(arm.joint_limits, 60, seed=seed)
        result = arm.ik(arm.fk(q_path), arm.rotation(q_path))
        assert result.resolved.any()  # the batched guess alone does not do
        assert result.reachable.all(), result.failure
        assert result.orientation_error.max() <= 1e-3 and result.step.max() <= 0.25


def test_a_zero_weight_frees_an_axis(wam):
    """(1, 1, 1, w, w, 0): the spoon's tilt is held, its rotation about the vertical is free."""
    level = wam.rotation(wam.q_rest)
    targets = wam.fk(wam.q_rest) + torch.linspace(0, 0.1, 20, dtype=DTYPE)[:, None] * torch.tensor([0.0, 1.0, 0.0])
    result = wam.ik(targets, level.expand(20, 3, 3), (1, 1, 1, 0.1, 0.1, 0.0))
    assert result.reachable.all()
    axis = wam.rotation(result.q)[:, :, 2]
    assert (axis[:, 2] - level[2, 2]).abs().max() < 2e-3  # the spoon axis keeps its angle to the vertical


def test_bad_ik_input_names_the_argument(wam):
    targets = wam.fk(wam.q_rest)[None]
    with pytest.raises(ValueError, match="orientations must have shape"):
        wam.ik(targets, torch.eye(3, dtype=DTYPE))
    with pytest.raises(ValueError, match="orientations must be rotation matrices"):
        wam.ik(targets, 2 * torch.eye(3, dtype=DTYPE)[None])
    with pytest.raises(ValueError, match="orientations: quaternions must have unit norm"):
        wam.ik(targets, torch.tensor([[1.0, 1.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"weights must have shape \(6,\)"):
        wam.ik(targets, torch.eye(3, dtype=DTYPE)[None], (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="weights must be >= 0"):
        wam.ik(targets, weights=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="max_joint_step must be a positive number"):
        wam.ik(targets, max_joint_step=0.0)
    with pytest.raises(ValueError, match=r"q_start must have shape \(7,\)"):
        wam.ik(targets, q_start=torch.zeros(3))
    with pytest.raises(ValueError, match=r"targets must have shape \(T >= 1, 3\)"):
        solve_ik(wam.kinematics, torch.zeros(4, 2), wam.joint_limits, wam.q_rest)


# --- rollouts ---------------------------------------------------------------------------------

def test_a_rollout_ik_cannot_follow_is_not_executed(task, monkeypatch):
    demo = task.load_demonstrations()[0].clone()
    demo[75] = torch.tensor([2.5, 0.0, 0.5], dtype=DTYPE)  # one point out of reach
    monkeypatch.setattr(task.arm, "execute", lambda *a, **k: pytest.fail("executed a path IK could not follow"))
    with pytest.raises(UnreachableError, match=r"not executed: targets: \d+ point\(s\) out of reach"):
        task.rollout(demo)


def test_a_rollout_with_a_jump_is_a_failed_trial(monkeypatch):
    """Through the learning loop: recorded as failed, the reason in its info, nothing executed."""
    from torchlatent import optimize

    task = FeedingTask()
    demos = task.load_demonstrations()[:12]
    monkeypatch.setattr(FeedingTask, "solve_ik", lambda self, path, strict=False: _jump(self, path))
    with pytest.warns(RuntimeWarning, match="failed"):
        history = optimize(task, demos, method="mi-gplvm", budget=1, n_seed=2, seed=0, progress=False)
    failed = [r for r in history.records if r.info.get("failed")]
    assert failed and all("would jump" in r.info["error"] for r in failed)


def _jump(task, path):
    """IK of a path whose middle point is moved far away: only a jump reaches it."""
    path = path.clone()
    path[len(path) // 2] = task.arm.fk(task.arm.q_rest + torch.tensor([1.5, 0, 0, 0, 0, 0, 0], dtype=DTYPE))
    return task.arm.ik(path, tolerance=task.ik_tolerance)


def test_keep_level_holds_the_spoon_vertical():
    task = FeedingTask(keep_level=0.1)
    assert task.metric_names == ("distance_m", "score", "tilt_rad")
    demo = task.load_demonstrations()[0]
    rollout = task.rollout(demo)
    assert rollout.info["tilt_rad"] < 0.1
    assert FeedingTask().tilt(FeedingTask().joint_path(demo)).max() > 0.3  # without it the spoon tilts
    with pytest.raises(ValueError, match="keep_level needs space='cartesian'"):
        FeedingTask(space="joint", keep_level=0.1)
    with pytest.raises(ValueError, match="keep_level must be a tilt bound"):
        FeedingTask(keep_level=-1.0)


def test_keep_level_config_key():
    from torchlatent.cli.config import ConfigError, load_config
    from torchlatent.cli.runner import make_task

    assert make_task(load_config(None, ["task.keep_level=0.2"])).keep_level == 0.2
    with pytest.raises(ConfigError, match="task.keep_level"):
        load_config(None, ["task.keep_level=4"])


# --- integrator, CLI ----------------------------------------------------------------------------

RK4_ARM = """<mujoco><option timestep="0.002" integrator="RK4"/>
  <default><geom contype="0" conaffinity="0"/><joint damping="0.1" armature="0.01"/></default>
  <worldbody><body name="a" pos="0 0 0.1"><joint name="j0" axis="0 0 1"/>
    <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
    <body name="b" pos="0.3 0 0"><joint name="j1" axis="0 1 0" range="-2 2"/>
      <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.5"/><site name="tip" pos="0.25 0 0"/>
    </body></body></worldbody></mujoco>"""


def test_execution_runs_the_files_integrator(tmp_path):
    assert Arm.wam().integrator == "EULER" and Arm.panda().integrator == "EULER"
    path = tmp_path / "rk4.xml"
    path.write_text(RK4_ARM)
    arm = Arm.from_mjcf(path, "tip")
    import mujoco

    assert arm.integrator == "RK4" and arm.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    q_ref = torch.linspace(0, 1, 50, dtype=DTYPE)[:, None] * torch.tensor([0.5, 0.3], dtype=DTYPE)
    run = arm.execute(q_ref.numpy(), duration=1.0)
    assert not run.diverged and np.abs(run.q - q_ref.numpy()).max() < 0.01


def test_demos_command_takes_robot_and_ee(tmp_path, capsys):
    out = tmp_path / "panda.npz"
    assert main(["demos", "--robot", "panda", "--n", "1", "--out", str(out)]) == 0
    with np.load(out) as archive:
        assert archive["demos"].shape == (1, 150, 3) and archive["joints"].shape == (1, 150, 7)
    scene = tmp_path / "my_scene.xml"
    scene.write_text((ASSETS / "wam" / "scene.xml").read_text()
                     .replace('file="wam.xml"', f'file="{ASSETS / "wam" / "wam.xml"}"')
                     .replace('file="../feeding/objects.xml"', f'file="{ASSETS / "feeding" / "objects.xml"}"'))
    assert main(["demos", "--robot", str(scene), "--ee", "flange", "--n", "1", "--out", str(tmp_path / "f.npz")]) == 0
    assert "wrote (1, 150, 3) demonstrations" in capsys.readouterr().out
