
import numpy as np
import pytest
import torch

from torchlatent.sim.arm import Arm
from torchlatent.sim.execute import JointExecutor
from torchlatent.sim.ik import UnreachableError
from torchlatent.tasks import FeedingTask
from torchlatent.tasks.motion import via_point_path

# Standard DH table of the 7-DoF WAM (a, alpha, d), Barrett WAM manual Table 5.
DH = [(0, -np.pi / 2, 0), (0, np.pi / 2, 0), (0.045, -np.pi / 2, 0.55), (-0.045, np.pi / 2, 0),
      (0, -np.pi / 2, 0.30), (0, np.pi / 2, 0), (0, 0, 0.06)]
SHOULDER_HEIGHT = 0.346  # base frame -> DH frame 0
SPOON = 0.12  # ee site past the flange (DH frame 7), along its z axis


def dh_ee_position(q):
    T = np.eye(4)
    T[2, 3] = SHOULDER_HEIGHT
    for (a, alpha, d), theta in zip(DH, q):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                          [0, sa, ca, d], [0, 0, 0, 1]])
    return (T @ np.array([0, 0, SPOON, 1.0]))[:3]


def mujoco_site_position(model, q, site="ee"):
    """MuJoCo's site_xpos for joint positions q (N, n): (N, 3)."""
    import mujoco  # after torchlatent.sim, which selects the offscreen GL backend

    data = mujoco.MjData(model)
    out = []
    for row in q.numpy():
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        out.append(data.site(site).xpos.copy())
    return torch.tensor(np.array(out))


@pytest.fixture(scope="module")
def setup():
    arm = Arm.wam()
    limits = arm.joint_limits
    g = torch.Generator().manual_seed(0)
    q = limits[0] + (limits[1] - limits[0]) * torch.rand(100, 7, generator=g, dtype=torch.float64)
    return arm, limits, q


def test_pytorch_kinematics_matches_mujoco(setup):
    arm, _, q = setup
    assert (arm.fk(q) - mujoco_site_position(arm.model, q)).abs().max() < 1e-6


def test_model_matches_published_dh_table(setup):
    arm, _, q = setup
    dh = torch.tensor(np.stack([dh_ee_position(row) for row in q.numpy()]))
    assert (arm.fk(q) - dh).abs().max() < 1e-6


def test_jacobian_matches_finite_differences(setup):
    arm, _, q = setup
    J = arm.jacobian(q[:5])
    eps = 1e-4
    for j in range(7):
        dq = torch.zeros(7, dtype=torch.float64)
        dq[j] = eps
        fd = (arm.fk(q[:5] + dq) - arm.fk(q[:5] - dq)) / (2 * eps)
        assert (fd - J[..., j]).abs().max() < 1e-5


def feeding_path(n_steps=150):
    points = torch.tensor([[0.35, -0.35, 0.30], [0.5, 0.1, 0.02], [0.3, 0.48, 0.37]], dtype=torch.float64)
    return via_point_path(points, torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64), n_steps)


def test_ik_then_fk_reproduces_a_reachable_path(setup):
    arm, limits, _ = setup
    path = feeding_path()
    result = arm.ik(path)
    assert result.reachable.all()
    assert (arm.fk(result.q) - path).norm(dim=-1).max() < 1e-3
    assert ((result.q >= limits[0]) & (result.q <= limits[1])).all()
    assert (result.q[1:] - result.q[:-1]).abs().max() < 0.1  # continuous along the path


def test_unreachable_point_is_reported(setup):
    arm, _, _ = setup
    far = torch.tensor([[2.0, 0.0, 0.3]], dtype=torch.float64)
    result = arm.ik(far)
    assert not result.reachable.any()
    with pytest.raises(UnreachableError, match="out of reach"):
        arm.ik(far, strict=True)


@pytest.fixture(scope="module")
def task():
    return FeedingTask()


def test_execution_tracks_the_commanded_path(task):
    path = feeding_path()
    rollout = task.rollout(path)
    assert not rollout.info["diverged"]
    assert rollout.info["tracking_error_m"] < 5e-3
    assert rollout.executed.shape == (150, 3)
    assert rollout.reward == pytest.approx(-rollout.info["distance_m"] ** 2)


def test_executing_a_demo_joint_path_tracks_it(task):
    demo = task.load_demonstrations()[0]
    q_ref = task.joint_path(demo)
    execution = task.arm.execute(q_ref.numpy(), task.duration)
    executed = task.arm.fk(torch.from_numpy(execution.q))
    assert (executed - task.arm.fk(q_ref)).norm(dim=-1).max() < 5e-3


def test_reward_is_eq18(task):
    path = feeding_path()
    lowest = path[path[:, 2].argmin()]
    assert task.reward(path) == pytest.approx(-((lowest - task.bowl) ** 2).sum().item())


def test_shipped_demos(task):
    demos = task.load_demonstrations()
    assert demos.shape == (50, 150, 3)
    distances = torch.tensor([task.distance(d) for d in demos])
    assert distances.min() > 0.01  # none aimed at the bowl
    assert distances.max() - distances.min() > 0.08  # a wide spread of rewards
    assert torch.isfinite(demos).all()


def test_demonstrations_are_repeatable(task):
    a = task.demonstrations(2, seed=5)
    b = FeedingTask().demonstrations(2, seed=5)
    assert torch.equal(a, b)


def test_bad_input(task):
    with pytest.raises(ValueError, match="out of the arm's reach"):
        FeedingTask(bowl=(3.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="bowl must be"):
        FeedingTask(bowl=(0.5, 0.0))
    with pytest.raises(ValueError, match="trajectory contains NaN"):
        task.rollout(torch.full((10, 3), float("nan")))
    with pytest.raises(ValueError, match="trajectory must have shape"):
        task.rollout(torch.zeros(10, 7))


def test_diverging_simulation_gives_penalty_and_warning(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    task = FeedingTask()
    task.model.actuator_ctrlrange[:] = [-1e12, 1e12]
    task.arm.executor = JointExecutor(task.model, np.full(7, 1e10), np.full(7, 1e8), np.tile([-1e12, 1e12], (7, 1)))
    with pytest.warns(RuntimeWarning, match="diverged"):
        rollout = task.rollout(feeding_path())
    assert rollout.reward == -1.0 and rollout.info["diverged"]


def test_render_scene_to_png(tmp_path):
    from torchlatent.sim.render import RenderingUnavailable, render_scene

    try:
        path = render_scene(Arm.wam().model, tmp_path / "scene.png", paths=[feeding_path().numpy()], width=160,
                            height=120)
    except RenderingUnavailable as err:
        pytest.skip(str(err))
    import matplotlib.pyplot as plt

    image = plt.imread(path)
    assert image.shape[:2] == (120, 160) and image[..., :3].std() > 0.01  # not a blank frame


@pytest.mark.parametrize("robot", ["wam", "panda"])
def test_shipped_demos_are_regenerated(robot):
    """Reproduced to 1e-14 rad. The Panda's were written by stepping in MuJoCo 4.0.1 (bit for bit
    there; MuJoCo 4.1.0 rounds differently, 1.3e-15 rad), the WAM's by the earlier per-step Python
    control loop; both kept, since the main job's results rest on them."""
    from torchlatent.tasks.feeding import DEFAULT_DEMOS

    with np.load(DEFAULT_DEMOS[robot]) as archive:
        shipped = torch.from_numpy(archive["joints"])
    regenerated = FeedingTask(space="joint", robot=robot).demonstrations(50)
    assert (regenerated - shipped).abs().max() < 1e-14


def test_render_video_to_mp4(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as imageio

    from torchlatent.sim.render import RenderingUnavailable, render_video

    q_path = np.zeros((10, 7))
    q_path[:, 1] = np.linspace(0.0, 1.0, 10)
    try:
        path = render_video(Arm.wam().model, q_path, tmp_path / "clip.mp4", duration=0.5, fps=10, width=64, height=48)
    except RenderingUnavailable as err:
        pytest.skip(str(err))
    frames = imageio.mimread(path)
    assert len(frames) == 6 and frames[0].shape == (48, 64, 3)
    assert np.abs(frames[0].astype(float) - frames[-1].astype(float)).mean() > 0.5  # the arm moved


def _first_nan_sample_stepping_in_python(executor, q_ref, duration):
    """The reference semantics: apply each step's control from Python and check after every step."""
    import mujoco

    from torchlatent.sim.execute import INSTABILITY_WARNINGS

    m, d = executor.model, mujoco.MjData(executor.model)
    q_c, qd_c, qdd_c = executor.reference(q_ref, duration)
    control = executor.inverse_dynamics(q_c, qd_c, qdd_c) + executor.kp * q_c + executor.kd * qd_c
    d.qpos[:], d.qvel[:] = q_c[0], qd_c[0]
    samples = np.round(np.linspace(0, q_c.shape[0] - 1, q_ref.shape[0])).astype(int)
    for step in range(q_c.shape[0] - 1):
        d.ctrl[:] = control[step]
        mujoco.mj_step(m, d)
        if d.warning.number[INSTABILITY_WARNINGS].any() or not np.isfinite(d.qpos).all():
            return int(np.searchsorted(samples, step + 1))
    return len(samples)


@pytest.mark.parametrize("case", ["control", "state"])
def test_divergence_is_found_at_the_step_it_happens(case, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    task = FeedingTask()
    q_ref = task.joint_path(feeding_path()).numpy()
    if case == "control":  # a reference leaping 1e9 rad half-way: its control exceeds MuJoCo's bound there
        q_ref[75:, 6] += 1e9
        executor = task.arm.executor
    else:  # an unstable PD loop: the state blows up and MuJoCo resets it
        executor = JointExecutor(task.model, np.full(7, 1e7), np.zeros(7), np.tile([-1e9, 1e9], (7, 1)))
    run = executor.run(q_ref, task.duration)
    first_nan = _first_nan_sample_stepping_in_python(executor, q_ref, task.duration)
    assert run.diverged and 0 < first_nan < len(q_ref)
    assert np.isnan(run.q[first_nan:]).all() and np.isfinite(run.q[:first_nan]).all()
