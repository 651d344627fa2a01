"""direction: minimize, for a task whose reward is a cost: the method maximises the negated cost,
everything a user reads (trials, best, history.csv, rollouts.jsonl, status, summaries, History)
holds the costs as told, and a reloaded study keeps minimising."""

import json
import textwrap

import numpy as np
import pytest
import torch

from torchlatent import Study
from torchlatent.cli import main
from torchlatent.cli.config import load_config
from torchlatent.cli.runner import run_experiment
from torchlatent.study.export import best_so_far, study_summary
from torchlatent.study.records import read_history_csv
from torchlatent.tasks import PointReachTask

CUSTOM = "experiments/configs/custom_task.yaml"


@pytest.fixture(scope="module")
def reach():
    task = PointReachTask()
    demos = task.demonstrations(10, n_steps=30, seed=0)
    return task, demos, np.array([task.reward(d) for d in demos])


def drive(study, task, costs: bool, n: int = 5):
    """Ask and tell ``n`` trials (the third one failed), telling costs (-reward) or rewards."""
    for k in range(n):
        trial = study.ask()
        if k == 2:
            study.fail(trial.number, "e-stop")
            continue
        reward = task.rollout(trial.trajectory).reward
        study.tell(trial.number, -reward if costs else reward)


@pytest.mark.parametrize("method", ["mi-gplvm", "reps"])
def test_minimising_costs_is_maximising_their_negatives(tmp_path, reach, method):
    task, demos, rewards = reach
    options = {"latent_dim": 2} if method == "mi-gplvm" else {"batch": 3}
    common = dict(method=method, n_seed=3, n_basis=5, n_trials=8, seed=0, **options)
    up = Study.create(tmp_path / "up", demos, rewards, **common)
    down = Study.create(tmp_path / "down", demos, -rewards, direction="minimize", **common)
    drive(up, task, costs=False)
    drive(down, task, costs=True)
    for a, b in zip(up.trials, down.trials, strict=True):  # the method saw the same numbers
        assert torch.equal(a.weights, b.weights) and a.state == b.state
        assert b.reward == -a.reward  # told costs, kept as costs (a failed trial: the highest cost)
    assert down.trials[2].state == "failed" and down.trials[2].reward == max(-rewards.min(), *[
        t.reward for t in down.trials[:2]])
    assert down.best_trial.number == up.best_trial.number
    assert down.best_trial.reward == min(t.reward for t in down.trials if t.state == "complete")
    assert best_so_far(down) == [None if v is None else -v for v in best_so_far(up)]

    again = Study.load(tmp_path / "down")  # kept in study.json
    assert again.direction == "minimize" and json.loads((tmp_path / "down/study.json").read_text())[
        "direction"] == "minimize"
    assert torch.equal(again.ask().weights, up.ask().weights)  # the next proposal too
    assert again.best_trial.number == up.best_trial.number and "direction='minimize'" in repr(again)

    rows = [r for r in read_history_csv(tmp_path / "down/history.csv")]
    assert [r["reward"] for r in rows if r["phase"] == "demo"] == (-rewards).tolist()
    assert [r["reward"] for r in rows if r["phase"] != "demo"] == [
        None if t.state == "failed" else t.reward for t in down.trials]
    lines = (tmp_path / "down/rollouts.jsonl").read_text().splitlines()
    assert [json.loads(line)["reward"] for line in lines] == [t.reward for t in down.trials]
    summary, summary_up = study_summary(again), study_summary(Study.load(tmp_path / "up", read_only=True))
    assert summary["direction"] == "minimize" and summary_up["direction"] == "maximize"
    assert summary["best_reward"] == -summary_up["best_reward"] == again.best_trial.reward
    assert summary["best_demo_reward"] == float((-rewards).min())


def test_direction_is_checked(tmp_path, reach):
    _, demos, rewards = reach
    with pytest.raises(ValueError, match="direction must be one of maximize, minimize, got 'down'"):
        Study.create(tmp_path / "s", demos, rewards, method="reps", n_basis=5, direction="down")
    assert not (tmp_path / "s").exists()
    study = Study.create(tmp_path / "s", demos, rewards, method="reps", n_basis=5)
    spec = json.loads((tmp_path / "s/study.json").read_text())
    assert spec["direction"] == "maximize"
    del spec["direction"]  # a study of an earlier version maximises
    (tmp_path / "s/study.json").write_text(json.dumps(spec))
    assert Study.load(tmp_path / "s").direction == "maximize" and study.direction == "maximize"
    (tmp_path / "s/study.json").write_text(json.dumps({**spec, "direction": "sideways"}))
    with pytest.raises(ValueError, match="direction must be one of maximize, minimize, got 'sideways'"):
        Study.load(tmp_path / "s")
    with pytest.raises(ValueError, match="config key 'direction' must be one of"):
        load_config(None, ["direction=minimise"])


def test_cli_study_of_costs(tmp_path, reach, capsys):
    task, demos, rewards = reach
    from torchlatent.primitives import save_demonstrations

    save_demonstrations(tmp_path / "demos.csv", demos)
    np.save(tmp_path / "costs.npy", -rewards)
    run = tmp_path / "robot"
    assert main(["study", "experiments/configs/feeding.yaml", "task.name=external",
                 f"task.demos={tmp_path / 'demos.csv'}", "task.n_demos=0",
                 f"task.demo_rewards={tmp_path / 'costs.npy'}", f"output.dir={run}",
                 "method.name=reps", "method.n_seed=3", "method.n_basis=5", "budget=3", "direction=minimize"]) == 0
    for cost in ("0.03", "0.001", "0.02"):
        capsys.readouterr()
        assert main(["ask", str(run)]) == 0
        number = capsys.readouterr().out.split()[0]
        assert main(["tell", str(run), number, cost]) == 0
    capsys.readouterr()
    assert main(["status", str(run)]) == 0
    out = capsys.readouterr().out
    assert "minimize (rewards are costs)" in out and "best: trial 1 (search), reward 0.001" in out
    assert main(["best", str(run)]) == 0 and "best: trial 1" in capsys.readouterr().out
    assert main(["status", str(run), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["best_reward"], summary["best_trial"], summary["direction"]) == (0.001, 1, "minimize")
    assert main(["trials", str(run), "--format", "json"]) == 0
    assert [r["reward"] for r in json.loads(capsys.readouterr().out)] == [0.03, 0.001, 0.02]


COST_TASK = '''
    from experiments.examples.reach_task import ReachTask
    from torchlatent import Rollout


    class CostReach(ReachTask):
        """ReachTask whose reward is a cost: the squared distance."""

        def reward(self, trajectory) -> float:
            return -super().reward(trajectory)

        def metrics(self, trajectory, reward: float) -> dict:
            return {"distance_m": reward ** 0.5}

        def rollout(self, trajectory) -> Rollout:
            executed = self.robot.execute(trajectory)
            cost = self.reward(executed)
            return Rollout(executed, cost, {"distance_m": cost ** 0.5})
'''


def test_run_of_a_task_that_returns_a_cost(tmp_path, monkeypatch):
    (tmp_path / "cost_reach.py").write_text(textwrap.dedent(COST_TASK))
    monkeypatch.syspath_prepend(str(tmp_path))
    common = ["budget=4", "method.n_seed=3", "task.n_demos=10", "method.mi_gplvm.latent_dim=2"]
    up = run_experiment(load_config(CUSTOM, [*common, f"output.dir={tmp_path / 'up'}", "output.plots=false"]),
                        progress=False)
    down = run_experiment(load_config(CUSTOM, [*common, f"output.dir={tmp_path / 'down'}", "direction=minimize",
                                               "task.target=cost_reach:CostReach"]), progress=False)
    assert down["direction"] == "minimize" and down["best_reward"] == -up["best_reward"]
    assert down["best_distance_m"] == up["best_distance_m"] and down["best_demo_reward"] == -up["best_demo_reward"]
    rows_up, rows_down = (read_history_csv(tmp_path / d / "history.csv") for d in ("up", "down"))
    assert [r["reward"] for r in rows_down] == [-r["reward"] for r in rows_up]
    from torchlatent.study.history import History

    history = History.load(tmp_path / "down" / "history.json")
    assert history.direction == "minimize" and history.best().reward == down["best_reward"]
    assert (tmp_path / "down" / "plots" / "latent.png").is_file()
    assert main(["--quiet", "run", CUSTOM, *common, f"output.dir={tmp_path / 'down'}", "direction=minimize",
                 "task.target=cost_reach:CostReach", "--resume", "budget=5"]) == 0  # resumed as it was made
    assert json.loads((tmp_path / "down" / "summary.json").read_text())["n_rollouts"] == 8
