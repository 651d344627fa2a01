"""The few-demonstration via-point task and its seeded stroke generator."""

import math
import subprocess
import sys

import pytest
import torch

from torchlatent.cli.config import load_config
from torchlatent.cli.runner import make_task
from torchlatent.tasks import ViaPointTask
from torchlatent.tasks.base import Task, goals_of, metric_names
from torchlatent.tasks.via_point import SHAPES, closest_distance, stroke_demos


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_stroke_demos_are_seeded_and_vary(shape):
    a, b = stroke_demos(shape, 6, seed=3), stroke_demos(shape, 6, seed=3)
    assert a.shape == (6, 100, 2) and torch.equal(a, b)
    assert not torch.equal(a, stroke_demos(shape, 6, seed=4))
    spread = (a - a.mean(0)).norm(dim=-1).mean()
    assert 1e-3 < spread < 2e-2  # millimetres to a centimetre of variability: real, not a copy
    assert stroke_demos(shape, 2, seed=0, n_dof=3).shape == (2, 100, 3)


def test_stroke_demos_same_across_processes():
    script = ("from torchlatent.tasks.via_point import stroke_demos; import hashlib; "
              "print(hashlib.sha256(stroke_demos('loop', 5, seed=9).numpy().tobytes()).hexdigest())")
    runs = {subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
            for _ in range(2)}
    assert len(runs) == 1


@pytest.mark.parametrize("n_dof", [2, 3])
def test_via_point_lies_off_the_mean_path_by_the_offset(n_dof):
    task = ViaPointTask(shape="s-curve", n_dof=n_dof, n_demos=6, demo_seed=12, via_phase=0.55, via_offset=0.004)
    mean = task.demonstrations().mean(0)
    k = round(0.55 * 99)
    assert (task.via_point - mean[k]).norm() == pytest.approx(0.004)
    tangent = mean[k + 1] - mean[k - 1]
    assert abs(float((task.via_point - mean[k]) @ tangent)) < 1e-9  # perpendicular to the path
    assert closest_distance(mean, task.via_point) <= 0.004 + 1e-12


def test_reward_metrics_and_rollout():
    task = ViaPointTask(shape="arc", n_demos=7, demo_seed=11, via_phase=0.3, via_offset=0.005)
    assert isinstance(task, Task) and metric_names(task) == ("distance_m",)
    assert goals_of(task) == {"1mm": ("distance_m", 1e-3), "0.2mm": ("distance_m", 2e-4)}
    demo = task.demonstrations()[0]
    reward = task.reward(demo)
    d = math.sqrt(-reward)
    assert d == pytest.approx(float((demo - task.via_point).norm(dim=-1).min()))
    assert task.metrics(demo, reward) == {"distance_m": pytest.approx(d)}
    rollout = task.rollout(demo)
    assert rollout.reward == pytest.approx(reward) and rollout.info["distance_m"] == pytest.approx(d)
    through = demo.clone()
    through[30] = task.via_point
    assert task.rollout(through).info["distance_m"] == 0.0
    lagged = ViaPointTask(shape="arc", n_demos=7, demo_seed=11, lag=2.0)
    assert not torch.equal(lagged.execute(demo), demo) and torch.equal(lagged.execute(demo)[0], demo[0])


def test_bad_arguments_are_named():
    for kwargs, name in [({"shape": "circle"}, "shape"), ({"via_phase": 1.0}, "via_phase"),
                         ({"via_offset": 0.0}, "via_offset"), ({"lag": -1.0}, "lag"), ({"n_dof": 4}, "n_dof"),
                         ({"n_demos": 0}, "n")]:
        with pytest.raises(ValueError, match=name):
            ViaPointTask(**kwargs)
    with pytest.raises(ValueError, match="trajectory"):
        ViaPointTask().reward(torch.zeros(10, 3))


def test_config_builds_it_from_task_options():
    config = load_config(None, ["task.name=via-point", "task.n_demos=6", "task.demo_seed=12",
                                "task.options={shape: s-curve, via_phase: 0.55, via_offset: 0.004}"])
    task = make_task(config)
    assert isinstance(task, ViaPointTask) and (task.n_demos, task.demo_seed, task.shape) == (6, 12, "s-curve")
    config = load_config(None, ["task.name=via-point", "task.options={shape: circle}"])
    with pytest.raises(ValueError, match="task.options.*shape"):
        make_task(config)
