"""GymnasiumTask on Reacher-v5 (gymnasium's MuJoCo envs) and PointMaze (goal-conditioned, gymnasium-robotics)."""

import pickle
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
import torch

from torchlatent import optimize
from torchlatent.cli.config import ConfigError, load_config
from torchlatent.cli.runner import load_demos, make_task, run_experiment
from torchlatent.tasks import GymnasiumTask
from torchlatent.tasks.gymnasium import PDController, env_defaults

MAZE = "PointMaze_OpenDense-v3"
FETCH = "FetchReachDense-v4"


def fetch_builds() -> bool:
    """False where gymnasium-robotics' Fetch envs cannot be built: with mujoco >= 3.12, whose joint-type
    enums its set_joint_qpos no longer recognises in a tuple (an AssertionError at make)."""
    try:
        GymnasiumTask(FETCH).close()
    except AssertionError:
        return False
    return True


needs_fetch = pytest.mark.skipif(not fetch_builds(), reason="gymnasium-robotics' Fetch envs do not build with "
                                 "this mujoco (>= 3.12): its set_joint_qpos rejects the joint-type enums")


@pytest.fixture(scope="module")
def reacher():
    return GymnasiumTask("Reacher-v5", seed=3)


@pytest.fixture(scope="module")
def reacher_demos(reacher):
    return reacher.demonstrations(n=12, seed=0)


class Explodes(gymnasium.Wrapper):
    """Reacher whose step raises once the first action exceeds 0.25 (a simulator that blows up)."""

    def step(self, action):
        if action[0] > 0.25:
            raise RuntimeError("simulation diverged")
        return super().step(action)


def exploding_reacher():
    return Explodes(gymnasium.make("Reacher-v5"))


def test_package_imports_without_gymnasium_and_names_the_extra():
    code = ("import sys; sys.modules['gymnasium'] = None\n"
            "import torchlatent, torchlatent.tasks\n"
            "from torchlatent.tasks import GymnasiumTask\n"
            "from torchlatent.cli.config import ConfigError, load_config\n"
            "from torchlatent.cli.runner import make_task\n"
            "try:\n    GymnasiumTask('Reacher-v5')\nexcept ImportError as err:\n    print(err)\n"
            "try:\n    make_task(load_config(None, ['task.name=gymnasium', 'task.env=Reacher-v5']))\n"
            "except ConfigError as err:\n    print(err)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.count('pip install "torchlatent[gym]"') == 2


def test_same_seed_same_episode_bit_for_bit(reacher, reacher_demos):
    again = GymnasiumTask("Reacher-v5", seed=3)
    a, b = reacher.rollout(reacher_demos[0]), again.rollout(reacher_demos[0])
    assert torch.equal(a.executed, b.executed) and a.reward == b.reward and a.info == b.info
    assert torch.equal(again.demonstrations(n=12, seed=0), reacher_demos)
    copied = pickle.loads(pickle.dumps(GymnasiumTask("Reacher-v5", mode="targets", seed=3)))  # envs made anew
    assert copied.rollout(copied.demonstrations(n=1, seed=0)[0]).info["steps"] == 50
    other = GymnasiumTask("Reacher-v5", seed=4)
    assert not torch.equal(other.context, reacher.context)  # the seed draws the target
    assert other.rollout(reacher_demos[0]).reward != a.reward
    assert a.info["episode_seed"] == 3 and a.info["steps"] == 50 and a.info["truncated"] and not a.info["terminated"]


def test_actions_mode_clips_and_records_it(reacher, reacher_demos):
    assert reacher_demos.shape == (12, 50, 2) and reacher_demos.dtype == torch.float64
    assert reacher.metric_names == ("return", "distance_m")
    big = 2.0 * torch.ones(50, 2)
    rollout = reacher.rollout(big)
    assert rollout.info["clipped_fraction"] == 1.0 and rollout.info["clip_excess"] == pytest.approx(1.0)
    assert torch.equal(rollout.executed, torch.ones(50, 2, dtype=torch.float64))
    assert reacher.rollout(reacher_demos[0]).info["clipped_fraction"] == 0.0  # demos are applied actions
    assert rollout.reward == pytest.approx(rollout.info["return"])


def test_shipped_demonstrations_reach_near_not_at_the_target(reacher, reacher_demos):
    distances = np.array([reacher.rollout(d).info["distance_m"] for d in reacher_demos])
    assert 0.003 < distances.min() and np.median(distances) < 0.06


def test_bad_input_names_the_argument(reacher):
    with pytest.raises(ValueError, match="mode"):
        GymnasiumTask("Reacher-v5", mode="torques")
    with pytest.raises(ValueError, match="trajectory must have shape"):
        reacher.rollout(torch.zeros(40, 2))
    with pytest.raises(ValueError, match="Box action spaces"):
        GymnasiumTask("CartPole-v1")
    with pytest.raises(ValueError, match="position"):
        GymnasiumTask("Pendulum-v1", mode="targets")
    with pytest.raises(ValueError, match="not a registered"):
        GymnasiumTask("NoSuchEnv-v0")
    with pytest.raises(ValueError, match="policy"):
        GymnasiumTask("Pendulum-v1").demonstrations(n=2)
    with pytest.raises(ValueError, match="seed"):
        GymnasiumTask("Reacher-v5", seed=-1)
    with pytest.raises(ValueError, match="kp"):
        PDController(kp=float("nan"))


def test_demonstrations_of_a_user_policy_reset_with_seeds():
    class Constant:
        def __init__(self):
            self.seeds = []

        def reset(self, seed):
            self.seeds.append(seed)

        def __call__(self, observation):
            return np.array([0.2 * len(self.seeds), 0.0])

    policy = Constant()
    demos = GymnasiumTask("Reacher-v5").demonstrations(policy, n=3, seed=10)
    assert policy.seeds == [10, 11, 12]
    assert torch.allclose(demos[:, :, 0], torch.tensor([0.2, 0.4, 0.6], dtype=torch.float64)[:, None].expand(3, 50))


def test_rollout_batch_matches_one_by_one_bit_for_bit(reacher, reacher_demos):
    trajectories = list(reacher_demos[:3])
    single = [reacher.rollout(t) for t in trajectories]
    for outcome, one in zip(reacher.rollout_batch(trajectories), single):
        assert torch.equal(outcome.executed, one.executed) and outcome.reward == one.reward and outcome.info == one.info


def test_async_rollout_batch_matches_too(reacher_demos):
    task = GymnasiumTask("Reacher-v5", seed=3, vectorization="async")
    try:
        trajectories = list(reacher_demos[:2])
        for outcome, t in zip(task.rollout_batch(trajectories), trajectories):
            one = task.rollout(t)
            assert torch.equal(outcome.executed, one.executed) and outcome.reward == one.reward
    finally:
        task.close()


def test_exceptions_are_failed_rollouts_never_a_crash(reacher, reacher_demos):
    task = GymnasiumTask(exploding_reacher, seed=3, horizon=50)
    bad = torch.zeros(50, 2, dtype=torch.float64)
    bad[20, 0] = 0.9
    with pytest.raises(RuntimeError, match="diverged"):
        task.rollout(bad)
    assert task.rollout(reacher_demos[1]).info["steps"] == 50  # the env is made afresh
    outcomes = task.rollout_batch([reacher_demos[1], bad, torch.zeros(50, 2)])
    assert isinstance(outcomes[1], RuntimeError) and outcomes[0].info["steps"] == outcomes[2].info["steps"] == 50
    demos = reacher_demos  # some exceed 0.25 (their rewards from the plain Reacher), so do samples near them
    assert (demos[:, :, 0].amax(1) > 0.25).any() and (demos[:, :, 0].amax(1) < 0.25).any()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        history = optimize(task, demos, method="reps", budget=16, n_seed=4, seed=0, progress=False,
                           batch_size=4, demo_rewards=torch.tensor([reacher.reward(d) for d in demos]))
    failed = [r.rollout for r in history.records if "error" in r.info]
    beyond = [r.rollout for r in history.records if r.commanded[:, 0].clamp(-1, 1).max() > 0.25]
    assert len(history.records) == 20 and failed and failed == beyond  # recorded as failed, the run goes on
    assert all("diverged" in r.info["error"] for r in history.records if "error" in r.info)


def test_a_short_run_improves_on_the_best_demo_fast(reacher, reacher_demos):
    best_demo = max(reacher.reward(d) for d in reacher_demos)
    history = optimize(reacher, reacher_demos, method="reps", budget=30, n_seed=5, seed=0, progress=False)
    assert history.best().reward > best_demo


def test_targets_mode_tracks_joint_angle_paths():
    task = GymnasiumTask("Reacher-v5", mode="targets", seed=3)
    demos = task.demonstrations(n=4, seed=0)
    assert demos.shape == (4, 50, 2) and task.n_dof == 2
    a, b = task.rollout(demos[0]), GymnasiumTask("Reacher-v5", mode="targets", seed=3).rollout(demos[0])
    assert torch.equal(a.executed, b.executed) and a.reward == b.reward
    assert (a.executed - demos[0]).abs().max() < 0.4  # rad: the PD law follows the demonstrated path
    batch = task.rollout_batch(list(demos[:2]))
    assert torch.equal(batch[0].executed, a.executed) and batch[0].reward == a.reward
    swapped = GymnasiumTask("Reacher-v5", mode="targets", seed=3, controller={"kp": 0.1, "angular": True})
    assert swapped.rollout(demos[0]).reward != a.reward


def test_targets_through_plus_minus_pi_stay_continuous():
    task = GymnasiumTask("Reacher-v5", mode="targets", seed=3)
    path = torch.zeros(50, 2, dtype=torch.float64)
    path[:, 0] = torch.linspace(0.0, 4.5, 50)  # the shoulder turns past pi
    executed = task.rollout(path).executed
    assert executed[:, 0].max() > np.pi and executed.diff(dim=0).abs().max() < 0.5
    assert (executed - path).abs().max() < 0.3


def test_goal_conditioned_env_dict_observations_context_and_success():
    task = GymnasiumTask(MAZE, seed=1, horizon=40)
    assert task.metric_names == ("return", "distance_m", "is_success")
    first, _ = task.make().reset(seed=1)
    assert torch.equal(task.context, torch.as_tensor(first["desired_goal"]))
    assert task.context_scale == env_defaults(MAZE).context_scale
    demos = task.demonstrations(n=3, seed=0)
    rollout = task.rollout(demos[0])
    assert set(rollout.info) >= {"return", "distance_m", "is_success"} and rollout.info["is_success"] in (0.0, 1.0)
    last = task.episode(demos[0])[0].observations[-1]
    assert rollout.info["distance_m"] == np.linalg.norm(last["achieved_goal"] - first["desired_goal"])
    targets = GymnasiumTask(MAZE, mode="targets", seed=1, horizon=40)
    path = targets.demonstrations(n=2, seed=0)
    assert path.shape == (2, 40, 2)  # the ball's (x, y): position "observation[0:2]"
    assert torch.equal(targets.rollout_batch(list(path))[1].executed, targets.rollout(path[1]).executed)


@needs_fetch
@pytest.mark.parametrize("mode", ["actions", "targets"])
def test_fetch_reach_both_modes(mode):
    task = GymnasiumTask(FETCH, mode=mode, seed=5)
    assert task.metric_names == ("return", "distance_m", "is_success") and task.horizon == 50
    demos = task.demonstrations(n=6, seed=0)
    assert demos.shape == (6, 50, 4 if mode == "actions" else 3)  # targets: the gripper's (x, y, z)
    again = GymnasiumTask(FETCH, mode=mode, seed=5)
    a, b = task.rollout(demos[0]), again.rollout(demos[0])
    assert torch.equal(a.executed, b.executed) and a.reward == b.reward and a.info == b.info
    assert torch.equal(task.context, torch.as_tensor(task.make().reset(seed=5)[0]["desired_goal"]))
    distances = [task.rollout(d).info["distance_m"] for d in demos]
    assert 0.01 < min(distances) < 0.1  # near the goal, not at it
    batch = task.rollout_batch(list(demos[:2]))
    assert torch.equal(batch[1].executed, task.rollout(demos[1]).executed)
    if mode == "targets":
        assert (a.executed - demos[0]).abs().max() < 0.03  # m: the P law on position deltas follows the path


def test_terminated_episodes_end_early_and_keep_their_shape():
    task = GymnasiumTask(MAZE, seed=1, horizon=80, continuing_task=False)
    goal = task.context.numpy()

    def straight_to_goal(observation):
        state = observation["observation"]
        return 5.0 * (goal - state[:2]) - 1.0 * state[2:]

    demo = task.demonstrations(straight_to_goal, n=1)[0]
    rollout = task.rollout(demo)
    assert rollout.info["terminated"] and not rollout.info["truncated"] and rollout.info["is_success"] == 1.0
    steps = rollout.info["steps"]
    assert steps < 80 and rollout.executed.shape == (80, 2)
    assert torch.equal(rollout.executed[steps:], rollout.executed[steps - 1].expand(80 - steps, 2))
    batch = task.rollout_batch([demo, demo])
    assert batch[0].info == rollout.info and torch.equal(batch[1].executed, rollout.executed)


def test_config_builds_the_task_and_runs_it(tmp_path):
    overrides = ["task.name=gymnasium", "task.env=Reacher-v5", "task.mode=actions", "task.options={seed: 3}",
                 "task.n_demos=8", "task.demos=generate", "budget=6", "method.name=reps", "method.n_seed=4",
                 f"output.dir={tmp_path / 'run'}", "output.plots=false"]
    config = load_config(None, overrides)
    task = make_task(config)
    assert isinstance(task, GymnasiumTask) and task.seed == 3 and task.mode == "actions"
    summary = run_experiment(config, progress=False)
    assert summary["n_rollouts"] == 10 and summary["best_distance_m"] is not None
    np.save(tmp_path / "log.npy", task.demonstrations(n=5, seed=9).numpy())  # e.g. a teleoperation log
    logged = load_config(None, overrides + [f"task.demos={tmp_path / 'log.npy'}", "task.n_demos=5"])
    assert torch.equal(load_demos(logged, make_task(logged)), task.demonstrations(n=5, seed=9))
    maze = make_task(load_config(None, ["task.name=gymnasium", f"task.env={MAZE}", "task.mode=targets",
                                        "task.make={continuing_task: false}", "task.options={horizon: 30}"]))
    assert maze.mode == "targets" and maze.horizon == 30 and maze.make_kwargs == {"continuing_task": False}
    with pytest.raises(ConfigError, match="task.env"):
        load_config(None, ["task.name=gymnasium"])
    with pytest.raises(ConfigError, match="task.mode"):
        load_config(None, ["task.name=gymnasium", "task.env=Reacher-v5", "task.mode=torques"])
    with pytest.raises(ConfigError, match="both set"):
        make_task(load_config(None, ["task.name=gymnasium", "task.env=Reacher-v5", "task.options={seed: 1}",
                                     "task.make={seed: 2}"]))
    with pytest.raises(ConfigError, match="task.env"):
        make_task(load_config(None, ["task.name=gymnasium", "task.env=NoSuchEnv-v0"]))


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["actions", "targets"])
def test_mi_gplvm_improves_on_the_best_reacher_demo(mode):
    task = GymnasiumTask("Reacher-v5", mode=mode, seed=0)
    demos = task.demonstrations(n=20, seed=0)
    best_demo = max(task.reward(d) for d in demos)
    history = optimize(task, demos, method="mi-gplvm", budget=30, n_seed=5, seed=0, progress=False, latent_dim=3)
    assert history.best().reward > best_demo


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["actions", "targets"])
def test_mi_gplvm_improves_on_the_best_maze_demo(mode):
    task = GymnasiumTask(MAZE, mode=mode, seed=1, horizon=60)
    demos = task.demonstrations(n=20, seed=0)
    best_demo = max(task.reward(d) for d in demos)
    history = optimize(task, demos, method="mi-gplvm", budget=30, n_seed=5, seed=0, progress=False, latent_dim=3)
    assert history.best().reward > best_demo


@pytest.mark.slow
@needs_fetch
@pytest.mark.parametrize("mode", ["actions", "targets"])
def test_mi_gplvm_improves_on_the_best_fetch_demo(mode):
    task = GymnasiumTask(FETCH, mode=mode, seed=5)
    demos = task.demonstrations(n=20, seed=0)
    best_demo = max(task.reward(d) for d in demos)
    history = optimize(task, demos, method="mi-gplvm", budget=30, n_seed=5, seed=0, progress=False, latent_dim=3)
    assert history.best().reward > best_demo


@pytest.mark.slow
def test_warm_start_across_goals(tmp_path):
    earlier = GymnasiumTask(MAZE, seed=1, horizon=40)
    demos = earlier.demonstrations(n=12, seed=0)
    optimize(earlier, demos, method="mi-gplvm", budget=6, n_seed=4, seed=0, progress=False, latent_dim=2,
             directory=tmp_path / "earlier")
    new = GymnasiumTask(MAZE, seed=2, horizon=40)
    assert not torch.equal(new.context, earlier.context)
    history = optimize(new, new.demonstrations(n=12, seed=0), method="mi-gplvm", budget=4, n_seed=4, seed=0,
                       progress=False, latent_dim=2, warm_start=[tmp_path / "earlier"])
    assert len(history.records) == 8
