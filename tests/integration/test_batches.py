"""Batches of trials (optimize(batch_size=q)), parallel rollouts (workers, rollout_batch) and the
surrogate's warm-started refits (BayesianOptimizer(refit_every=k))."""

import pytest
import torch

from torchlatent import BayesianOptimizer, StopRun, Study, make_method, optimize
from torchlatent.cli.config import ConfigError, load_config
from torchlatent.cli.runner import run_experiment
from torchlatent.study.parallel import RolloutPool
from torchlatent.study.records import read_history_csv
from torchlatent.tasks import FeedingTask, PointReachTask

TASK = PointReachTask()
DEMOS = TASK.demonstrations(16, n_steps=40, seed=0)
LATENT = {"n_seed": 4, "seed": 0, "progress": False, "latent_dim": 2}


def rows(history):
    return [(r.rollout, r.phase, r.weights.tolist(), r.reward, r.info.get("error")) for r in history.records]


@pytest.fixture(scope="module")
def batched():
    return optimize(TASK, DEMOS, "mi-gplvm", budget=6, batch_size=3, **LATENT)


def test_a_batch_proposes_distinct_points(batched):
    assert [r.phase for r in batched.records] == ["seed"] * 4 + ["search"] * 6
    assert [r.rollout for r in batched.records] == list(range(10))
    batch = torch.stack([r.point for r in batched.records[6:9]])  # the asks were 3 seeds, 1 seed + 2, 3, 1
    assert torch.pdist(batch).min() > 1e-6


def test_pure_exploration_batches_through_the_method(tmp_path):
    history = optimize(TASK, DEMOS, "mi-gplvm", budget=6, batch_size=3, batch_acquisition="pure-exploration",
                       directory=tmp_path / "run", **LATENT)
    assert history.surrogate.batch == "pure-exploration"
    batch = torch.stack([r.point for r in history.records[6:9]])
    assert torch.pdist(batch).min() > 1e-3
    config = point_reach_config(tmp_path, "configured", "method.mi_gplvm.batch_acquisition=pure-exploration")
    assert config["method"]["mi_gplvm"]["batch_acquisition"] == "pure-exploration"


def test_workers_give_the_same_history(batched):
    assert rows(optimize(TASK, DEMOS, "mi-gplvm", budget=6, batch_size=3, workers=2, **LATENT)) == rows(batched)


def test_a_run_resumed_mid_batch_gives_the_same_history(tmp_path, batched):
    def stop_after_7(record, history):
        if record.rollout == 7:
            raise StopRun("interrupted")

    with pytest.raises(StopRun):
        optimize(TASK, DEMOS, "mi-gplvm", budget=6, batch_size=3, directory=tmp_path, callback=stop_after_7,
                 **LATENT)
    assert [t.number for t in Study.load(tmp_path, read_only=True).pending] == [8]
    resumed = optimize(TASK, DEMOS, "mi-gplvm", budget=6, batch_size=3, directory=tmp_path, **LATENT)
    assert rows(resumed) == rows(batched)


@pytest.mark.parametrize("method, options", [("reps", {"batch": 3}), ("cmaes", {"popsize": 3})])
def test_population_batches_stay_within_a_generation(method, options):
    history = optimize(TASK, DEMOS, method, budget=7, n_seed=1, batch_size=4, progress=False, **options)
    assert len(history.records) == 8 and all(r.phase == "search" for r in history.records)


class BatchTask(PointReachTask):
    """Executes a batch itself; the second rollout of each batch fails."""

    def __init__(self, fail_all: bool = False, extra: int = 0):
        super().__init__()
        self.batches, self.fail_all, self.extra = [], fail_all, extra

    def rollout_batch(self, trajectories):
        self.batches.append(len(trajectories))
        if self.fail_all:
            raise RuntimeError("the lab is closed")
        outcomes = [self.rollout(t) for t in trajectories] + [self.rollout(trajectories[0])] * self.extra
        if len(outcomes) > 1:
            outcomes[1] = RuntimeError("arm 2 is down")
        return outcomes


def test_task_rollout_batch_results_are_told_in_order():
    task = BatchTask()
    with pytest.warns(RuntimeWarning, match="arm 2 is down"):
        history = optimize(task, DEMOS, "reps", budget=5, n_seed=1, batch_size=3, progress=False, batch=3)
    assert task.batches == [3, 3]
    errors = [r.info.get("error") for r in history.records]
    assert errors == [None, "RuntimeError: arm 2 is down", None] * 2
    worst = min(history.demo_rewards.min().item(), history.records[0].reward)
    assert history.records[1].reward == worst  # the method is told the worst reward so far


def test_task_rollout_batch_failures():
    with pytest.warns(RuntimeWarning, match="the lab is closed"):
        history = optimize(BatchTask(fail_all=True), DEMOS, "reps", budget=2, n_seed=1, batch_size=3,
                           progress=False, batch=3)
    assert all(r.info["error"] == "RuntimeError: the lab is closed" for r in history.records)
    with pytest.raises(RuntimeError, match="the lab is closed"):
        optimize(BatchTask(fail_all=True), DEMOS, "reps", budget=2, n_seed=1, batch_size=3, progress=False,
                 on_failure="stop", batch=3)
    with pytest.raises(ValueError, match="returned 4 results for 3 trajectories"):
        optimize(BatchTask(extra=1), DEMOS, "reps", budget=2, n_seed=1, batch_size=3, progress=False, batch=3)
    with pytest.raises(ValueError, match="workers=2: the task executes its batches itself"):
        optimize(BatchTask(), DEMOS, "reps", budget=2, batch_size=3, workers=2, progress=False)


class StopSecond(PointReachTask):
    def __init__(self):
        super().__init__()
        self.calls = 0

    def rollout(self, trajectory):
        self.calls += 1
        if self.calls == 2:
            raise StopRun("nobody at the robot")
        return super().rollout(trajectory)


def test_stop_run_in_a_sequential_batch_leaves_the_rest_unexecuted(tmp_path):
    task = StopSecond()
    with pytest.raises(StopRun):
        optimize(task, DEMOS, "reps", budget=5, n_seed=1, batch_size=3, directory=tmp_path, progress=False, batch=3)
    study = Study.load(tmp_path, read_only=True)
    assert task.calls == 2 and study.n_finished == 1 and [t.number for t in study.pending] == [1, 2]


@pytest.mark.parametrize("kwargs, match", [({"batch_size": 0}, "batch_size"), ({"workers": 0}, "workers"),
                                           ({"batch_size": 1.5}, "batch_size")])
def test_bad_batch_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        optimize(TASK, DEMOS, "reps", budget=2, progress=False, **kwargs)


class Unpicklable(PointReachTask):
    def __init__(self):
        super().__init__()
        self.hook = lambda: None


def test_rollout_pool_keeps_the_order_and_returns_errors():
    with pytest.raises(ValueError, match="task must be picklable"):
        RolloutPool(Unpicklable(), 2)
    task = FeedingTask()
    demos = task.load_demonstrations()[:3]
    with RolloutPool(task, 2, threads=1) as pool:
        outcomes = pool.rollout_batch([demos[0], torch.zeros(5, 2), demos[1], demos[2]])
    assert isinstance(outcomes[1], ValueError) and "trajectory must have shape" in str(outcomes[1])
    for outcome, demo in zip([outcomes[0], *outcomes[2:]], demos):
        expected = task.rollout(demo)  # one MuJoCo model per worker, the same bits as in this process
        assert torch.equal(outcome.executed, expected.executed) and outcome.reward == expected.reward


def point_reach_config(tmp_path, name, *overrides):
    return load_config("experiments/configs/feeding.yaml", [
        "task.name=point-reach", "task.n_demos=12", "budget=3", "method.n_seed=3", "method.mi_gplvm.latent_dim=2",
        "output.plots=false", f"output.dir={tmp_path / name}", *overrides])


def test_config_passes_batch_size_and_workers(tmp_path, monkeypatch):
    import torchlatent.cli.runner as runner

    seen = {}

    def recording(*args, **kwargs):
        seen.update(batch_size=kwargs["batch_size"], workers=kwargs["workers"])
        return optimize(*args, **{**kwargs, "workers": 1})

    monkeypatch.setattr(runner, "optimize", recording)
    summary = run_experiment(point_reach_config(tmp_path, "run", "method.batch_size=2", "task.workers=3"),
                             progress=False)
    assert seen == {"batch_size": 2, "workers": 3} and summary["n_rollouts"] == 6
    assert [r["rollout"] for r in read_history_csv(tmp_path / "run" / "history.csv")][12:] == list(range(6))


@pytest.mark.parametrize("override, match", [
    ("method.batch_size=0", "'method.batch_size' must be >= 1"),
    ("task.workers=0", "'task.workers' must be >= 1"),
    ("method.batch_size=two", "'method.batch_size' must be an integer"),
    ("method.mi_gplvm.surrogate_refit_every=0", "option 'surrogate_refit_every' of method 'mi-gplvm' must be >= 1"),
    ("method.mi_gplvm.batch_acquisition=spread", "batch_acquisition"),
])
def test_bad_batch_config(tmp_path, override, match):
    with pytest.raises(ConfigError, match=match):
        point_reach_config(tmp_path, "bad", override)


# ---------------------------------------------------------------------- warm-started refits
def observations(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(n, 2, generator=g, dtype=torch.float64) * 2 - 1
    return X, -((X - 0.3) ** 2).sum(-1)


BOX = torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64)


def test_refits_from_the_defaults_every_k_observations():
    X, R = observations(16)
    bo = BayesianOptimizer(BOX, refit_every=3)
    bo.observe(X[:8], R[:8])
    full = []
    for n in range(8, 16):
        bo.fit()
        full.append(bo.n_full_fit)
        bo.observe(X[n:n + 1], R[n:n + 1])
    assert full == [8, 8, 8, 11, 11, 11, 14, 14]
    cold = BayesianOptimizer(BOX)
    cold.observe(X[:8], R[:8])
    cold.fit()
    assert cold.n_full_fit == 8 and cold.hyperparameters.keys() == bo.hyperparameters.keys()


def test_a_restored_optimizer_continues_the_warm_starts():
    X, R = observations(12)
    bo = BayesianOptimizer(BOX, refit_every=4)
    bo.observe(X[:9], R[:9])
    bo.suggest()
    bo.observe(X[9:10], R[9:10])  # a warm-started fit comes next
    restored = BayesianOptimizer.from_state_dict(bo.state_dict())
    assert torch.equal(restored.suggest(), bo.suggest())
    again = BayesianOptimizer.from_state_dict(bo.state_dict())  # the observations of the last fit: no new fit
    assert torch.equal(again.suggest(), bo.suggest())


def test_refit_every_is_checked():
    with pytest.raises(ValueError, match="refit_every"):
        BayesianOptimizer(BOX, refit_every=0)
    with pytest.raises(ValueError, match="refit_every > 1 needs surrogate='gp'"):
        BayesianOptimizer(BOX, refit_every=2, surrogate="saas-map")
    W = torch.randn(12, 6, dtype=torch.float64)
    method = make_method("mi-gplvm", W, W[:, 0], n_seed=3, latent_dim=2, surrogate_refit_every=5)
    assert method.surrogate.refit_every == 5
