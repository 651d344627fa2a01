import subprocess
import sys

import pytest
import torch

from torchlatent import History, Rollout, Task, optimize, run_latent_bo
from torchlatent.tasks import PointReachTask


@pytest.fixture(scope="module")
def small_run():
    task = PointReachTask()
    demos = task.demonstrations(20, n_steps=60, seed=0)
    history = run_latent_bo(task, demos, n_iterations=4, latent_dim=2, n_seed=4, seed=0, progress=False)
    return task, demos, history


def test_history_contents(small_run):
    _, demos, history = small_run
    assert len(history.records) == 8
    assert [r.phase for r in history.records] == ["seed"] * 4 + ["search"] * 4
    assert [r.rollout for r in history.records] == list(range(8))
    assert history.demo_rewards.shape == (20,)
    assert history.mi.shape == (33,)
    record = history.records[0]
    assert record.point.shape == (2,) and record.weights.shape == (33,) and record.executed.shape == (60, 3)
    assert record.commanded.shape == (60, 3)
    assert history.rewards.tolist() == [r.reward for r in history.records]
    assert history.best().reward == max(history.rewards.tolist())
    rows = history.to_records()
    assert {"rollout", "phase", "reward", "distance_m"} <= rows[0].keys()
    times = [r.wall_time for r in history.records]
    assert times == sorted(times)


def test_seed_rollouts_execute_reprojected_demos(small_run):
    task, demos, history = small_run
    from torchlatent import fit_latent_model

    model = fit_latent_model(demos, history.demo_rewards, latent_dim=2)
    latents = model.gplvm.latent
    for record in history.records[:4]:
        assert torch.cdist(record.point[None], latents).min() < 1e-12


def test_search_rollouts_lie_in_the_latent_box(small_run):
    _, _, history = small_run
    low, high = history.demo_latent.min(0).values, history.demo_latent.max(0).values
    for record in history.records[4:]:
        assert (record.point >= low - 1e-6).all() and (record.point <= high + 1e-6).all()


def test_save_load_round_trip(small_run, tmp_path):
    _, _, history = small_run
    history.save(tmp_path / "h.json")
    loaded = History.load(tmp_path / "h.json")
    assert loaded.to_records() == history.to_records()
    for a, b in zip(loaded.records, history.records):
        assert torch.equal(a.point, b.point) and torch.equal(a.executed, b.executed)
    assert torch.equal(loaded.mi, history.mi)


def test_interrupted_run_resumes_from_its_directory_without_re_executing(small_run, tmp_path):
    task, demos, history = small_run
    calls = []

    class StopAfter(PointReachTask):
        def __init__(self, limit):
            super().__init__()
            self.limit = limit

        def rollout(self, trajectory):
            if len(calls) == self.limit:
                raise KeyboardInterrupt
            calls.append(1)
            return super().rollout(trajectory)

    with pytest.raises(KeyboardInterrupt):
        optimize(StopAfter(5), demos, "mi-gplvm", budget=4, n_seed=4, seed=0, directory=tmp_path / "run",
                 progress=False, latent_dim=2)
    resumed = optimize(StopAfter(100), demos, "mi-gplvm", budget=4, n_seed=4, seed=0, directory=tmp_path / "run",
                       progress=False, latent_dim=2)
    assert len(calls) == 8  # 5 before the interruption, 3 after: nothing executed twice
    assert [r.reward for r in resumed.records] == [r.reward for r in history.records]


def test_callback_sees_every_rollout():
    task = PointReachTask()
    seen = []
    run_latent_bo(task, task.demonstrations(12, n_steps=40), 2, latent_dim=2, n_seed=3,
                  callback=lambda record, history: seen.append(record.rollout), progress=False)
    assert seen == [0, 1, 2, 3, 4]


SCRIPT = """
import hashlib, json
from torchlatent import run_latent_bo
from torchlatent.tasks import PointReachTask
task = PointReachTask()
h = run_latent_bo(task, task.demonstrations(20, n_steps=50, seed=1), 3, latent_dim=2, n_seed=4, seed=7, progress=False)
payload = [(r.point.tolist(), r.weights.tolist(), r.reward) for r in h.records]
print(hashlib.sha256(json.dumps(payload).encode()).hexdigest())
"""


def test_same_seed_same_history_across_processes():
    digests = [
        subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True).stdout.strip()
        for _ in range(2)
    ]
    assert digests[0] == digests[1] and len(digests[0]) == 64


class ConstantTask:
    def reward(self, trajectory):
        return -1.0

    def rollout(self, trajectory):
        return Rollout(torch.as_tensor(trajectory), -1.0)


class NaNTask(ConstantTask):
    def reward(self, trajectory):
        return float("nan")


def test_task_protocol():
    assert isinstance(PointReachTask(), Task)
    assert isinstance(ConstantTask(), Task)


@pytest.mark.parametrize(
    "task, demos, kwargs, match",
    [
        (ConstantTask(), PointReachTask().demonstrations(12, n_steps=30), {}, "no information"),
        (NaNTask(), PointReachTask().demonstrations(12, n_steps=30), {}, "rewards contains NaN"),
        (PointReachTask(), torch.full((12, 30, 3), float("nan")), {}, "demos contains NaN"),
        (PointReachTask(), torch.zeros(12, 30), {}, "demos must have rank 3"),
        (PointReachTask(), PointReachTask().demonstrations(5, n_steps=30), {"n_seed": 3}, "latent_dim \\+ 2"),
        (PointReachTask(), PointReachTask().demonstrations(12, n_steps=30), {"n_seed": 20}, "n_seed=20"),
        (PointReachTask(), PointReachTask().demonstrations(12, n_steps=30), {"latent_dim": 40}, "latent_dim=40"),
    ],
)
def test_bad_input(task, demos, kwargs, match):
    with pytest.raises(ValueError, match=match):
        run_latent_bo(task, demos, 2, progress=False, **{"n_seed": 4, **kwargs})


def rollouts_to_1cm(history):
    search = [r for r in history.records if r.phase == "search"]
    return next((i + 1 for i, r in enumerate(search) if r.info["distance_m"] < 0.01), None)


@pytest.mark.slow
def test_point_reach_reaches_1cm_in_most_seeds():
    hits = []
    for seed in range(10):
        task = PointReachTask()
        history = run_latent_bo(task, task.demonstrations(50, seed=seed), 30, seed=seed, progress=False)
        hits.append(rollouts_to_1cm(history))
    assert sum(h is not None for h in hits) >= 8, hits
