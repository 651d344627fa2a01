"""The README's Python snippets (Methods, Drive it from your robot) as NOTES-lab.md gives them,
run as written on a small point-reach task standing in for the user's robot."""

import numpy as np
import torch

from torchlatent import DemoSet, Study, make_method, registry
from torchlatent.primitives.io import load_demonstrations
from torchlatent.tasks import PointReachTask


def test_methods_snippet():
    task = PointReachTask()
    data = DemoSet.from_task(task, list(task.demonstrations(20, seed=0)), n_basis=11)
    W, R = data.weights, data.rewards  # (N, D), (N,)
    assert sorted(registry()) == ["bo-full", "cmaes", "gplvm", "mi-gplvm", "mi-gplvm-adaptive", "mi-gplvm-hybrid",
                                  "reps", "turbo-full"]
    method = make_method("mi-gplvm", W, R, seed=0, n_seed=10, latent_dim=4)
    proposals = method.ask(2)
    rewards = torch.tensor([task.reward(data.promp.trajectory(p.weights, data.n_steps)) for p in proposals])
    method.tell(proposals, rewards)
    state = method.state_dict()
    assert [p.phase for p in proposals] == ["seed", "seed"] and not method.pending and state


def test_study_snippet(tmp_path, monkeypatch):
    task = PointReachTask()
    demos = task.demonstrations(14, n_steps=40, seed=0)
    np.save(tmp_path / "my_demos.npy", demos.numpy())
    np.save(tmp_path / "my_demo_rewards.npy", np.array([task.reward(d) for d in demos]))
    monkeypatch.chdir(tmp_path)
    executions = []

    def execute(trajectory):  # the user's robot
        executions.append(trajectory)
        if len(executions) == 2:
            raise RuntimeError("joint limit")
        rollout = task.rollout(trajectory)
        return rollout.executed, rollout.reward

    demos = load_demonstrations("my_demos.npy")  # (N, T, r)
    study = Study.create("runs/robot", demos, np.load("my_demo_rewards.npy"),
                         method="mi-gplvm", n_seed=3, seed=0, n_trials=6, n_basis=5, latent_dim=2)
    while study.n_finished < study.n_trials:
        trial = study.ask()  # .number, .trajectory (T, r), .phase
        try:
            executed, reward = execute(trial.trajectory)
        except RuntimeError as err:
            study.fail(trial.number, str(err))  # told the worst reward so far
            continue
        study.tell(trial.number, reward, executed=executed)
    best = Study.load("runs/robot").best_trial
    assert len(executions) == 6 and best.number != 1 and best.reward == study.best_trial.reward
