"""Study integrity: one commit point per trial, rolled-back appends, careful repair, run ids,
symlinks refused. Each test is one numbered failure of issue 20 (``itemN`` in its name)."""

import csv
import errno
import io
import json
import math
import os
import threading
import warnings

import numpy as np
import pytest
import torch

import torchlatent.study.run_directory as run_directory_module
from torchlatent import Study
from torchlatent.cli import main
from torchlatent.study import driver
from torchlatent.study.run_directory import RunDirectory, RunDirectoryError
from torchlatent.tasks import PointReachTask
from torchlatent.tasks.base import Rollout
from torchlatent.tasks.interactive import InteractiveTask, read_trajectory


@pytest.fixture(scope="module")
def reach():
    task = PointReachTask()
    demos = task.demonstrations(6, n_steps=12, seed=0)
    return task, demos, [task.reward(d) for d in demos]


def new_study(path, reach, **kwargs):
    _, demos, rewards = reach
    options = {"method": "cmaes", "popsize": 3, "n_seed": 2, "seed": 0, "n_basis": 4,
               "metric_names": ("distance_m",), **kwargs}
    return Study.create(path, demos, rewards, **options)


def lines(path):
    return path.read_bytes().splitlines(keepends=True)


# ---------------------------------------------------------------------------------- high
def test_item1_a_bad_metric_or_info_commits_nothing_and_a_retell_is_taken(tmp_path, reach):
    study = new_study(tmp_path / "s", reach)
    study.ask()
    for info in ({"distance_m": "abc"}, {"distance_m": [1.0]}, {"x": object()}):
        with pytest.raises(ValueError, match="info"):
            study.tell(0, -0.01, info=info)
    assert lines(tmp_path / "s" / "rollouts.jsonl") == []
    study.tell(0, -0.01, info={"distance_m": 0.004})
    again = Study.load(tmp_path / "s")
    assert [t.number for t in again.trials] == [0] and again.trials[0].info == {"distance_m": 0.004}
    assert main(["tell", str(tmp_path / "s"), "1", "-0.01", "--info", '{"distance_m": "abc"}']) == 2
    assert main(["status", str(tmp_path / "s")]) == 0


class InfoTask:
    """A task whose rollouts report ``info`` (with one declared metric)."""

    metric_names = ("distance_m",)

    def __init__(self, info):
        self.info, self.base = info, PointReachTask()

    def reward(self, trajectory):
        return self.base.reward(trajectory)

    def metrics(self, trajectory, reward):
        return {"distance_m": 0.1}

    def rollout(self, trajectory):
        return Rollout(trajectory, -0.5, dict(self.info))


@pytest.mark.parametrize("info, key", [({"distance_m": "n/a"}, "distance_m"), ({"spread": math.nan}, "spread")])
def test_item1_item6_bad_info_of_a_task_is_a_failed_rollout_naming_the_key(tmp_path, reach, info, key):
    _, demos, _ = reach
    with pytest.warns(RuntimeWarning, match=key):
        history = driver.optimize(InfoTask(info), demos, "cmaes", budget=1, n_seed=2, n_basis=4,
                                  directory=tmp_path / "r", progress=False, popsize=3)
    assert len(history.records) == 3
    study = Study.load(tmp_path / "r")
    assert all(t.state == "failed" and key in t.info["error"] for t in study.trials)


def enospc_after(monkeypatch, name, n_bytes):
    """The next os.write to a file called ``name`` writes ``n_bytes`` and then fails (ENOSPC)."""
    real = os.write

    def write(fd, data):
        if os.readlink(f"/proc/self/fd/{fd}").endswith("/" + name):
            monkeypatch.setattr(run_directory_module.os, "write", real)
            real(fd, bytes(data)[:n_bytes])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(run_directory_module.os, "write", write)


def test_item2_a_failed_append_is_rolled_back(tmp_path, reach, monkeypatch):
    study = new_study(tmp_path / "s", reach)
    study.ask(2)
    study.tell(0, -0.1)
    before = (tmp_path / "s" / "rollouts.jsonl").read_bytes()
    enospc_after(monkeypatch, "rollouts.jsonl", 40)
    with pytest.raises(OSError, match="No space"):
        study.tell(1, -0.2)
    assert (tmp_path / "s" / "rollouts.jsonl").read_bytes() == before  # no torn fragment left
    study.tell(1, -0.2)
    study.tell(study.ask().number, -0.3)
    assert [t.reward for t in Study.load(tmp_path / "s").trials] == [-0.1, -0.2, -0.3]


def test_item3_a_damaged_last_line_with_its_newline_is_never_cut(tmp_path, reach):
    study = new_study(tmp_path / "s", reach)
    study.ask()
    study.tell(0, -0.1)
    path = tmp_path / "s" / "rollouts.jsonl"
    damaged = path.read_bytes()[:-30] + b"#\n"
    path.write_bytes(damaged)
    with pytest.raises(RunDirectoryError, match="line 1 is not valid JSON"):
        Study.load(tmp_path / "s")
    assert main(["ask", str(tmp_path / "s")]) == 2
    assert path.read_bytes() == damaged
    torn = damaged[:-30]  # no newline: the torn tail of an append that never returned
    path.write_bytes(torn)
    with pytest.raises(RunDirectoryError, match="the file was cut"):  # but the state says trial 0 was told
        Study.load(tmp_path / "s")
    assert path.read_bytes() == torn


def test_item4_out_onto_a_file_of_the_run_is_refused(tmp_path, reach):
    new_study(tmp_path / "s", reach)
    run = tmp_path / "s"
    for name in ("rollouts.jsonl", "history.csv", "study.json", "method_state.pt.tmp", ".lock"):
        before = (run / name).read_bytes() if (run / name).exists() else None
        assert main(["ask", str(run), "--out", str(run / name)]) == 2
        assert ((run / name).read_bytes() if (run / name).exists() else None) == before
    assert RunDirectory(run).is_run_file(run / "plots" / "latent.png")
    assert not RunDirectory(run).is_run_file(run / "trial.csv")
    assert main(["ask", str(run), "--out", str(tmp_path / "trial.csv")]) == 0


def test_item5_a_live_study_refuses_a_directory_recreated_under_it(tmp_path, reach):
    p1 = new_study(tmp_path / "s", reach)
    p1.ask()
    p2 = new_study(tmp_path / "s", reach, overwrite=True, seed=1)
    p2.ask()
    before = (tmp_path / "s" / "rollouts.jsonl").read_bytes()
    with pytest.raises(RunDirectoryError, match="now holds another run"):
        p1.tell(0, -0.1)
    with pytest.raises(RunDirectoryError, match="now holds another run"):
        p1.ask()
    assert (tmp_path / "s" / "rollouts.jsonl").read_bytes() == before
    p2.tell(0, -0.2)
    assert [t.reward for t in Study.load(tmp_path / "s").trials] == [-0.2]


# ---------------------------------------------------------------------------------- medium
def test_item8_a_reward_too_large_for_the_surrogate_is_refused(tmp_path, reach):
    study = new_study(None, reach)
    study.ask()
    for reward in (1e308, -1e200, 10 ** 400):
        with pytest.raises(ValueError, match="reward must be a finite number"):
            study.tell(0, reward)
    assert study.n_finished == 0


def test_item9_planted_symlinks_are_refused_not_followed(tmp_path, reach):
    study = new_study(tmp_path / "s", reach)
    victim = tmp_path / "victim.txt"
    victim.write_text("mine\n")
    (tmp_path / "s" / ".lock").unlink()
    (tmp_path / "s" / ".lock").symlink_to(victim)
    with pytest.raises(RunDirectoryError, match="symbolic link"):
        study.ask()
    (tmp_path / "s" / ".lock").unlink()
    (tmp_path / "s" / "method_state.pt.tmp").symlink_to(victim)
    with pytest.raises(RunDirectoryError, match="symbolic link"):
        study.ask()
    (tmp_path / "s" / "method_state.pt.tmp").unlink()
    rollouts = tmp_path / "s" / "rollouts.jsonl"
    rollouts.unlink()
    rollouts.symlink_to(victim)
    with pytest.raises(RunDirectoryError, match="symbolic link"):
        Study.load(tmp_path / "s")
    assert victim.read_text() == "mine\n"


def test_item11_a_malformed_executed_file_keeps_the_reward_and_names_the_file(tmp_path):
    def answer(prompt):
        (tmp_path / "rollout_000.executed.csv").write_text("phase,q0,q1\n0,1\n1,x,2\n")
        return "-0.25"

    task = InteractiveTask(tmp_path, input_fn=answer, output=io.StringIO())
    with pytest.warns(RuntimeWarning, match="rollout_000.executed.csv line 2"):
        rollout = task.rollout(torch.zeros(3, 2))
    assert rollout.reward == -0.25 and torch.equal(rollout.executed, torch.zeros(3, 2, dtype=torch.float64))
    assert "rollout_000.executed.csv" in rollout.info["executed_error"]


def test_item12_a_completed_trial_with_an_error_key_is_not_counted_as_failed(tmp_path, reach):
    study = new_study(tmp_path / "s", reach)
    study.ask(2)
    study.tell(0, -0.1, info={"error": "a warning of the robot's, the motion ran"})
    study.fail(1, "gripper fault")
    rows = list(csv.DictReader((tmp_path / "s" / "history.csv").open()))
    assert (rows[-2]["error"], rows[-2]["state"]) == ("", "complete")
    assert (rows[-1]["error"], rows[-1]["state"]) == ("gripper fault", "failed")


@pytest.mark.parametrize("state", [{}, [1, 2], {"n_finished": "x", "method": {}}, {"n_finished": 0, "method": 3}])
def test_item13_a_malformed_state_file_is_a_clear_error(tmp_path, reach, state):
    new_study(tmp_path / "s", reach)
    torch.save(state, tmp_path / "s" / "method_state.pt")
    with pytest.raises(RunDirectoryError, match="method_state.pt"):
        Study.load(tmp_path / "s")


def test_item13_a_study_json_without_a_key_is_a_clear_error(tmp_path, reach):
    new_study(tmp_path / "s", reach)
    spec = json.loads((tmp_path / "s" / "study.json").read_text())
    del spec["n_basis"]
    (tmp_path / "s" / "study.json").write_text(json.dumps(spec))
    with pytest.raises(RunDirectoryError, match="n_basis"):
        Study.load(tmp_path / "s")


# ---------------------------------------------------------------------------------- low
def test_item14_an_unknown_trial_state_is_refused(tmp_path, reach):
    study = new_study(tmp_path / "s", reach)
    study.ask()
    study.tell(0, -0.1)
    path = tmp_path / "s" / "rollouts.jsonl"
    entry = json.loads(path.read_text())
    path.write_text(json.dumps({**entry, "state": "running"}) + "\n")
    with pytest.raises(RunDirectoryError, match="line 1: state must be"):
        Study.load(tmp_path / "s")


def test_item17_a_reader_never_sees_the_state_ahead_of_the_trials(tmp_path, reach, monkeypatch):
    writer = new_study(tmp_path / "s", reach)
    writer.ask(2)
    writer.tell(0, -0.1)
    real = RunDirectory.read_jsonl_tail

    def tell_in_between(path, required=()):  # the writer's tell lands between the reader's two reads
        monkeypatch.setattr(RunDirectory, "read_jsonl_tail", staticmethod(real))
        writer.tell(1, -0.2)
        return real(path, required)

    monkeypatch.setattr(RunDirectory, "read_jsonl_tail", staticmethod(tell_in_between))
    reader = Study.load(tmp_path / "s", read_only=True)
    assert [t.number for t in reader.trials] == [0, 1]


def test_item18_numpy_and_torch_rewards_are_taken(tmp_path, reach):
    study = new_study(None, reach)
    for reward in [np.float32(-0.5), np.int64(-2), torch.tensor(-0.25)]:
        assert study.tell(study.ask().number, reward).reward == float(reward)
    trial = study.ask()
    for bad in (True, "1", torch.zeros(2), None):
        with pytest.raises(ValueError, match="reward must be a finite number"):
            study.tell(trial.number, bad)
    assert study.tell(trial.number, np.array(-1.0)).reward == -1.0


def test_item19_trajectory_files_are_checked_and_read_bounded(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("phase,q0,q1\n0,1,2\n1,3\n")
    with pytest.raises(ValueError, match="t.csv line 3"):
        read_trajectory(path, ["q0", "q1"])
    path.write_text("phase,q0,q1\n0,1,2\n1,3,abc\n")
    with pytest.raises(ValueError, match="t.csv line 3"):
        read_trajectory(path, ["q0", "q1"])
    with pytest.raises(ValueError, match="larger than"):
        read_trajectory("/dev/zero", ["q0"])


def test_item20_overwrite_does_not_follow_a_symlinked_plots_folder(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "latent.png").write_text("my figure")
    run = RunDirectory(tmp_path / "run")
    run.create()
    (tmp_path / "run" / "plots").symlink_to(mine)
    run.create(overwrite=True)
    assert (mine / "latent.png").read_text() == "my figure" and not (tmp_path / "run" / "plots").exists()


def test_item22_a_reward_file_with_a_bom_after_a_directory_in_its_place(tmp_path):
    task = InteractiveTask(tmp_path, wait_for_files=True, poll_seconds=0.01, output=io.StringIO())
    reward = tmp_path / "rollout_000.reward"
    reward.mkdir()

    def answer():
        reward.rmdir()
        reward.write_bytes("\ufeffid:0\n-0.5\n".encode())

    timer = threading.Timer(0.3, answer)
    timer.start()
    with pytest.warns(RuntimeWarning, match="cannot be read"):
        assert task._wait_for_reward(reward, "id:0") == -0.5
    timer.join()


# ---------------------------------------------------------------------------------- derived writes
def test_a_failed_derived_write_keeps_the_trial_and_is_repaired(tmp_path, reach, monkeypatch):
    study = new_study(tmp_path / "s", reach)
    study.ask(2)
    enospc_after(monkeypatch, "history.csv", 5)
    with pytest.warns(RuntimeWarning, match="trial 0 is recorded"):
        study.tell(0, -0.1)
    study.tell(1, -0.2)  # caught up and repaired first
    rows = (tmp_path / "s" / "history.csv").read_text().splitlines()
    assert [r.split(",")[2] for r in rows[-2:]] == ["0", "1"] and len(rows) == 1 + 6 + 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [t.number for t in Study.load(tmp_path / "s").trials] == [0, 1]


@pytest.mark.parametrize("change", [{"reward": "abc"}, {"reward": 1e308}, {"weights": None}, {"weights": [[1.0]] * 12},
                                    {"context": [0.0, 1.0, 2.0]}])
def test_item8_item13_crafted_warm_start_entries_name_the_directory(tmp_path, reach, change):
    from torchlatent.study.earlier_runs import read_earlier_runs

    study = new_study(tmp_path / "old", reach, context=[0.5])
    study.ask()
    study.tell(0, -0.1)
    path = tmp_path / "old" / "rollouts.jsonl"
    path.write_text(json.dumps({**json.loads(path.read_text()), **change}) + "\n")
    with pytest.raises(ValueError, match=f"warm_start run {tmp_path / 'old'}: rollouts.jsonl entry 1"):
        read_earlier_runs([str(tmp_path / "old")], 4, 3, torch.tensor([0.0]), None, None)


def test_item13_deeply_nested_json_is_a_clear_error(tmp_path):
    path = tmp_path / "rollouts.jsonl"
    path.write_text("[" * 100000 + "]" * 100000 + "\n")
    with pytest.raises(RunDirectoryError, match="line 1 is not valid JSON"):
        RunDirectory.read_jsonl(path)


def test_item23_tell_executed_on_a_study_created_from_python(tmp_path, reach):
    study = new_study(tmp_path / "s", reach)
    trial = study.ask()
    executed = tmp_path / "executed.csv"
    assert main(["ask", str(tmp_path / "s"), "--out", str(executed)]) == 0
    assert main(["tell", str(tmp_path / "s"), str(trial.number), "-0.5", "--executed", str(executed)]) == 0
    assert [t.reward for t in Study.load(tmp_path / "s").trials] == [-0.5]


def test_the_driver_holds_a_new_directory_locked_from_its_creation_to_the_end(tmp_path, reach):
    from torchlatent.study.run_directory import RunDirectoryBusy

    _, demos, _ = reach
    seen = []

    def another_writer(record, history):
        with pytest.raises(RunDirectoryBusy):
            with RunDirectory(tmp_path / "r").lock():
                pass
        seen.append(record.rollout)

    driver.optimize(InfoTask({}), demos, "cmaes", budget=1, n_seed=2, n_basis=4, directory=tmp_path / "r",
                    progress=False, callback=another_writer, popsize=3)
    assert seen == [0, 1, 2]
    with RunDirectory(tmp_path / "r").lock():  # released at the end
        pass
