"""Run directories: marker, lock, what --overwrite deletes, clear errors before anything is written."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from torchlatent import Rollout, optimize
from torchlatent.cli import main
from torchlatent.cli.config import ConfigError, load_config
from torchlatent.cli.runner import demo_rewards, run_experiment
from torchlatent.study.records import read_history_csv
from torchlatent.study.run_directory import RunDirectory, RunDirectoryError
from torchlatent.tasks import PointReachTask

FEEDING = str(Path("experiments/configs/feeding.yaml").resolve())
REACH = ["task.name=point-reach", "task.bowl=[0.5,0.0,0.0]", "task.n_demos=12", "method.n_seed=3", "budget=2",
         "method.mi_gplvm.latent_dim=2", "output.plots=false"]
CONSOLE = str(Path(sys.executable).with_name("torchlatent"))


def reach(tmp_path, *extra, name="run"):
    return load_config(FEEDING, REACH + [f"output.dir={tmp_path / name}", *extra])


def cli_error(args, capsys) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("torchlatent: error:")
    return err


def test_the_working_directory_does_not_shadow_libraries(tmp_path):
    (tmp_path / "yaml.py").write_text("open('SHADOWED', 'w').close()\n")
    (tmp_path / "mujoco.py").write_text("open('SHADOWED', 'w').close()\n")
    result = subprocess.run([CONSOLE, "run", "missing.yaml"], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 2 and "does not exist" in result.stderr
    assert not (tmp_path / "SHADOWED").exists()


def test_a_second_writer_is_refused_naming_the_holder(tmp_path):
    run_experiment(reach(tmp_path), progress=False)
    with RunDirectory(tmp_path / "run").lock():
        for extra in (["--resume"], ["--overwrite"]):
            result = subprocess.run([CONSOLE, "run", FEEDING, *REACH, f"output.dir={tmp_path / 'run'}", *extra],
                                    capture_output=True, text=True)
            assert result.returncode == 2 and f"in use by pid {os.getpid()}" in result.stderr
    assert main(["run", FEEDING, *REACH, f"output.dir={tmp_path / 'run'}", "--resume", "--quiet"]) == 0


def test_users_files_are_never_clobbered(tmp_path, capsys, monkeypatch):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "config.yaml").write_text("my own\n")
    monkeypatch.chdir(mine)
    err = cli_error(["run", FEEDING, *REACH, "output.dir=.", "--quiet"], capsys)
    assert "not a torchlatent run" in err and (mine / "config.yaml").read_text() == "my own\n"
    run_dir = tmp_path / "run"
    run_experiment(reach(tmp_path, "output.plots=true"), progress=False)
    (run_dir / "plots" / "my_figure.png").write_bytes(b"png")
    (run_dir / "notes.txt").write_text("keep")
    run_experiment(reach(tmp_path, "output.plots=false"), overwrite=True, progress=False)
    assert (run_dir / "plots" / "my_figure.png").exists() and (run_dir / "notes.txt").read_text() == "keep"
    assert not (run_dir / "plots" / "learning_curve.png").exists()


@pytest.mark.parametrize(
    "extra, message",
    [(["method.mi_gplvm.kappa=.inf"], "must be a finite number"),
     (["method.n_seed=30"], "'method.n_seed' = 30 exceeds the 12 demonstrations"),
     (["method.mi_gplvm.latent_dim=40"], "latent_dim' = 40 exceeds the 33 ProMP weights")],
)
def test_bad_settings_are_refused_before_anything_is_written(tmp_path, capsys, extra, message):
    err = cli_error(["run", FEEDING, *REACH, f"output.dir={tmp_path / 'run'}", *extra], capsys)
    assert message in err and not (tmp_path / "run").exists()


def test_output_dir_that_is_a_file(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert "is a file" in cli_error(["run", FEEDING, *REACH, f"output.dir={tmp_path / 'f'}"], capsys)
    assert "lies under the file" in cli_error(["run", FEEDING, *REACH, f"output.dir={tmp_path / 'f' / 'r'}"], capsys)


def test_resume_rules(tmp_path, capsys, monkeypatch):
    assert "holds no run to resume" in cli_error(["run", FEEDING, *REACH, f"output.dir={tmp_path / 'r'}",
                                                  "--resume"], capsys)
    assert "exclude each other" in cli_error(["run", FEEDING, *REACH, f"output.dir={tmp_path / 'r'}", "--resume",
                                              "--overwrite"], capsys)
    monkeypatch.chdir(tmp_path)
    assert main(["run", FEEDING, *REACH, "output.dir=./runs/x", "--quiet"]) == 0
    summary = json.loads((tmp_path / "runs/x/summary.json").read_text())
    assert main(["run", FEEDING, *REACH, "output.dir=runs/x", "--resume", "--quiet"]) == 0  # same directory
    assert json.loads((tmp_path / "runs/x/summary.json").read_text())["wall_time_s"] == summary["wall_time_s"]
    (tmp_path / "runs/x/config.yaml").write_text("seed: [")
    assert "not valid YAML" in cli_error(["run", FEEDING, *REACH, "output.dir=runs/x", "--resume"], capsys)


def test_damaged_records_name_the_file_and_line(tmp_path, capsys):
    run_experiment(reach(tmp_path), progress=False)
    jsonl = tmp_path / "run" / "rollouts.jsonl"
    lines = jsonl.read_text().splitlines()
    entry = json.loads(lines[1])
    del entry["reward"]
    jsonl.write_text("\n".join([lines[0], json.dumps(entry), *lines[2:]]) + "\n")
    before = jsonl.read_bytes()
    err = cli_error(["suggest", str(tmp_path / "run")], capsys)
    assert "rollouts.jsonl line 2 lacks the keys ['reward']" in err and jsonl.read_bytes() == before
    (tmp_path / "run" / "demos.npz").write_bytes(b"")
    assert "damaged" in cli_error(["status", str(tmp_path / "run")], capsys)


def test_torn_last_line_is_tolerated_by_readers_and_cut_by_writers(tmp_path):
    path = tmp_path / "x.jsonl"
    path.write_text('{"a": 1}\n{"a": 2}\n{"a"')
    assert RunDirectory.read_jsonl(path) == [{"a": 1}, {"a": 2}]
    assert path.read_text().endswith('{"a"')  # readers write nothing
    RunDirectory.read_jsonl(path, repair=True)
    assert path.read_text() == '{"a": 1}\n{"a": 2}\n'
    path.write_text('{"a": 1}\n{"a"\n{"a": 3}\n')
    with pytest.raises(RunDirectoryError, match="line 2 is not valid JSON"):
        RunDirectory.read_jsonl(path, repair=True)


class WildRewards(PointReachTask):
    """Every third rollout returns NaN, one returns a reward beyond float32."""

    def __init__(self, bad=float("nan")):
        super().__init__()
        self.calls, self.bad = 0, bad

    def rollout(self, trajectory):
        rollout = super().rollout(trajectory)
        self.calls += 1
        if self.calls % 3 == 0:
            return Rollout(rollout.executed, self.bad, rollout.info)
        if self.calls == 2:
            return Rollout(rollout.executed, -3.5e39, rollout.info)
        return rollout


def test_non_finite_rewards_are_failed_rollouts_and_rewards_stay_float64(tmp_path):
    task = WildRewards()
    demos = task.demonstrations(12, n_steps=40)
    with pytest.warns(RuntimeWarning, match="non-finite reward"):
        history = optimize(task, demos, "mi-gplvm", budget=4, n_seed=3, directory=tmp_path / "r", progress=False,
                           latent_dim=2)
    failed = [r for r in history.records if r.info.get("failed")]
    assert len(failed) == 2 and all(np.isfinite(r.reward) for r in history.records)
    assert history.records[1].reward == -3.5e39  # beyond float32, kept exactly
    rows = read_history_csv(tmp_path / "r" / "history.csv")
    assert [r["reward"] for r in rows if r["phase"] != "demo"][1] == -3.5e39
    resumed = optimize(WildRewards(), demos, "mi-gplvm", budget=4, n_seed=3, directory=tmp_path / "r",
                       progress=False, latent_dim=2)
    assert [r.reward for r in resumed.records] == [r.reward for r in history.records]


@pytest.mark.parametrize("bad", ["abc", None, torch.tensor([1.0, 2.0])])
def test_a_reward_that_is_not_a_number_stops_with_a_clear_error(tmp_path, bad):
    with pytest.raises(ValueError, match="must return a real number as reward"):
        optimize(WildRewards(bad), PointReachTask().demonstrations(12, n_steps=40), "reps", budget=4, n_seed=3,
                 directory=tmp_path / "r", progress=False, batch=3)


def test_demo_rewards_are_kept_one_by_one_and_keyed(tmp_path):
    config = reach(tmp_path)
    run = RunDirectory(tmp_path / "run")
    run.create()
    task = PointReachTask()
    demos = task.demonstrations(5, n_steps=30)
    asked = []

    class Person:
        def reward(self, demo):
            if len(asked) == 3:
                raise EOFError("input closed")
            asked.append(1)
            return task.reward(demo)

    with pytest.raises(EOFError):
        demo_rewards(run, config, Person(), demos)
    asked.clear()
    rewards = demo_rewards(run, config, Person(), demos)  # resumes with demo 3
    expected = torch.tensor([task.reward(d) for d in demos], dtype=torch.float64)
    assert len(asked) == 2 and torch.allclose(rewards, expected)
    with pytest.raises(ConfigError, match="other demos or reward settings"):
        demo_rewards(run, reach(tmp_path, "task.bowl=[0.4,0.0,0.0]"), task, demos)


def test_yaml_alias_bomb_in_task_options_stays_fast(tmp_path):
    lines = ["task:", "  name: custom", "  target: experiments.examples.reach_task:ReachTask",
             "  demos: experiments/data/reach_demos.csv", "  options:", "    a0: &a0 [1, 2]"]
    lines += [f"    a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}]" for i in range(1, 14)]
    (tmp_path / "bomb.yaml").write_text("\n".join(lines) + "\n")
    config = load_config(tmp_path / "bomb.yaml", [f"output.dir={tmp_path / 'run'}"])
    from torchlatent.cli.runner import _check_same_config, prepare_run

    run = prepare_run(config, resume=False, overwrite=False)  # 4**13 leaves if expanded
    _check_same_config(run, config)


def test_sweep_and_report_of_a_task_without_distance(tmp_path, monkeypatch):
    (tmp_path / "plain_task.py").write_text(
        "from torchlatent import Rollout\n"
        "from torchlatent.tasks import PointReachTask\n"
        "class Plain:\n"
        "    def __init__(self):\n        self.robot = PointReachTask()\n"
        "    def reward(self, t):\n        return 1.0 + self.robot.reward(t)\n"
        "    def rollout(self, t):\n        e = self.robot.execute(t)\n        return Rollout(e, self.reward(e))\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    np.save(tmp_path / "demos.npy", PointReachTask().demonstrations(12, n_steps=30).numpy())
    from toolkit.curves import report_sweep

    from torchlatent.cli.sweep import run_sweep

    config = load_config(FEEDING, REACH + ["task.name=custom", "task.target=plain_task:Plain",
                                           f"task.demos={tmp_path / 'demos.npy'}", f"output.dir={tmp_path / 'sw'}",
                                           "sweep.methods=[mi-gplvm]", "sweep.seeds=[0]", "sweep.workers=1"])
    monkeypatch.setenv("PYTHONPATH", str(tmp_path) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    lines = list(run_sweep(config))
    assert "best reward" in lines[0]
    table = report_sweep(tmp_path / "sw")
    assert "best reward of the run (median)" in table  # a run shorter than n_seed + 30 executions
    summary = json.loads((tmp_path / "sw" / "mi-gplvm" / "seed0" / "summary.json").read_text())
    assert summary["best_reward"] > 0 and "best_distance_m" not in summary
    shutil.rmtree(tmp_path / "sw")


@pytest.mark.parametrize("name, content", [("e.npy", b""), ("e.npz", b""), ("z.npy", None)])
def test_empty_demo_files_are_named(tmp_path, name, content):
    from torchlatent.primitives.io import load_demonstrations

    path = tmp_path / name
    if content is None:
        np.save(path, np.zeros((0, 10, 3)))
    else:
        path.write_bytes(content)
    with pytest.raises(ValueError, match=str(path)):
        load_demonstrations(path)
