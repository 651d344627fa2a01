"""``tell``, ``status`` and ``trials`` without torch (issue 22 item 9): a tell appends the trial
to rollouts.jsonl through pending.json and the next ask's load replays it. Checked: no torch in
the process, the same trials as a study driven in process, nothing lost in a crash between the
tell and the next ask, the same refusals and rollback, the same output of status and trials, and
the fall-back to loading the Study whenever pending.json cannot be trusted."""

import csv
import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import torchlatent.study.run_directory as run_directory_module
from torchlatent import Study
from torchlatent.cli import main
from torchlatent.study import journal
from torchlatent.study.export import TRIAL_COLUMNS, format_rows, study_summary, trial_rows
from torchlatent.tasks import PointReachTask

HEAVY = ("torch", "botorch", "gpytorch", "mujoco", "matplotlib", "scipy", "sympy")


@pytest.fixture(scope="module")
def reach():
    task = PointReachTask()
    demos = task.demonstrations(8, n_steps=20, seed=0)
    return task, demos, [task.reward(d) for d in demos]


def new_study(path, reach, method="reps", **options):
    _, demos, rewards = reach
    options = {"latent_dim": 2, **options} if method == "mi-gplvm" else {"batch": 3, **options}
    return Study.create(path, demos, rewards, method=method, n_seed=3, seed=0, n_trials=9, n_basis=5,
                        metric_names=("distance_m",), **options)


def cli(capsys, *args) -> str:
    capsys.readouterr()
    assert main([str(a) for a in args]) == 0
    return capsys.readouterr().out


def state_bytes(path: Path) -> bytes:
    return (path / "method_state.pt").read_bytes()


# ---------------------------------------------------------------------- no torch
def test_tell_status_and_trials_in_a_subprocess_import_no_torch(tmp_path, reach, capsys):
    study = new_study(tmp_path / "s", reach)
    run = tmp_path / "s"
    numbers = [t.number for t in study.ask(3)]
    executed = tmp_path / "executed.csv"
    with executed.open("w") as f:
        f.write("phase,q0,q1,q2\n" + "".join(f"{k / 19!r},0.1,0.2,0.3\n" for k in range(20)))
    before = state_bytes(run)
    commands = [["tell", run, numbers[0], "-1.5e-05", "--info", '{"distance_m": 0.01}'],
                ["tell", run, numbers[1], "--fail", "unsafe"],
                ["tell", run, numbers[2], "--reward", "-0.2", "--executed", executed],
                ["status", run], ["status", run, "--json"], ["trials", run, "--format", "csv"]]
    wrapper = ("import sys; from torchlatent.cli import main; code = main(sys.argv[1:]); "
               f"print('LOADED', sorted(m for m in {HEAVY!r} if m in sys.modules)); sys.exit(code)")
    for command in commands:
        done = subprocess.run([sys.executable, "-c", wrapper, *map(str, command)], capture_output=True, text=True,
                              check=True)
        assert done.stdout.splitlines()[-1] == "LOADED []", (command, done.stdout, done.stderr)
    assert state_bytes(run) == before  # the method learns of the trials at the next ask
    again = Study.load(run, read_only=True)
    assert [(t.number, t.state) for t in again.trials] == [(0, "complete"), (1, "failed"), (2, "complete")]
    assert again.trials[0].info == {"distance_m": 0.01} and again.trials[0].reward == -1.5e-05
    assert again.trials[1].reward == min(min(reach[2]), -1.5e-05)
    assert again.trials[2].executed.shape == (20, 3) and float(again.trials[2].executed[0, 1]) == 0.2
    assert Study.load(run).ask().number == 3  # the next ask replays the three and saves the state
    assert state_bytes(run) != before


def test_importtime_of_a_tell_lists_no_torch(tmp_path, reach):
    study = new_study(tmp_path / "s", reach)
    number = study.ask().number
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "torchlatent.cli", "tell", str(tmp_path / "s"),
                           str(number), "-0.5"], capture_output=True, text=True, check=True)
    imported = {line.split("|")[-1].strip() for line in done.stderr.splitlines() if line.startswith("import time:")}
    assert "torchlatent.study.journal" in imported and not imported & set(HEAVY)


# ---------------------------------------------------------------------- the same trials as in process
@pytest.mark.parametrize("method", ["reps", "mi-gplvm"])
def test_journal_tells_then_asks_give_the_in_process_trials(tmp_path, reach, capsys, method):
    task = reach[0]
    live = new_study(tmp_path / "live", reach, method)
    new_study(tmp_path / "shell", reach, method)
    shell = tmp_path / "shell"
    for k in range(9):
        trial = live.ask()
        number, phase = cli(capsys, "ask", shell).split()
        assert (int(number), phase) == (trial.number, trial.phase)
        before = state_bytes(shell)
        if k == 4:
            live.fail(trial.number, "gripper")
            cli(capsys, "tell", shell, number, "--fail", "gripper")
        else:
            reward = task.rollout(trial.trajectory).reward
            live.tell(trial.number, reward)
            assert f"reward {reward!r} recorded" in cli(capsys, "tell", shell, number, repr(reward))
        assert state_bytes(shell) == before  # told through pending.json
    shelled = Study.load(shell, read_only=True)
    assert len(shelled.trials) == len(live.trials) == 9
    for a, b in zip(live.trials, shelled.trials):
        assert (a.number, a.phase, a.state, a.reward, a.info) == (b.number, b.phase, b.state, b.reward, b.info)
        assert torch.equal(a.weights, b.weights) and torch.equal(a.point, b.point)
    assert history_rows(shell) == history_rows(tmp_path / "live")


def history_rows(path):
    with (path / "history.csv").open(newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(f)]


# ---------------------------------------------------------------------- crashes
def test_a_crash_after_a_journal_commit_loses_nothing(tmp_path, reach, capsys, monkeypatch):
    study = new_study(tmp_path / "s", reach)
    run = tmp_path / "s"
    first, second = (t.number for t in study.ask(2))
    cli(capsys, "tell", run, first, "-0.3")

    def die(self, row):
        raise KeyboardInterrupt  # killed after the commit, before the history.csv row

    monkeypatch.setattr(journal.HistoryCSV, "append_row", die)
    assert main(["tell", str(run), str(second), "-0.2"]) == 130  # "interrupted"
    monkeypatch.undo()
    assert main(["tell", str(run), str(second), "-0.1"]) == 2  # committed: a second tell is refused
    assert "already finished" in capsys.readouterr().err
    assert "2 finished" in cli(capsys, "status", run) and "pending: none" in cli(capsys, "status", run)
    assert cli(capsys, "ask", run).split()[0] == "2"  # the ask replays both and repairs history.csv
    again = Study.load(run, read_only=True)
    assert [(t.number, t.reward) for t in again.trials] == [(first, -0.3), (second, -0.2)]
    assert json.loads((run / "pending.json").read_text())["n_finished"] == 2  # the state saved by the ask
    rows = [line.split(",") for line in (run / "history.csv").read_text().splitlines()[1 + 8:]]
    assert [(r[2], r[4]) for r in rows] == [(str(first), "-0.3"), (str(second), "-0.2")]


def test_a_crash_between_the_state_and_pending_json_falls_back_to_the_study(tmp_path, reach, capsys):
    study = new_study(tmp_path / "s", reach)
    run = tmp_path / "s"
    number = study.ask().number
    record = json.loads((run / "pending.json").read_text())
    (run / "pending.json").write_text(json.dumps({**record, "state_sha256": "0" * 64}))  # of another state
    assert journal.open_journal(run) is None
    before = state_bytes(run)
    cli(capsys, "tell", run, number, "-0.4")  # through Study.tell, which saves the state and pending.json
    assert state_bytes(run) != before and journal.open_journal(run) is not None
    assert [t.reward for t in Study.load(run).trials] == [-0.4]


def test_a_pending_json_of_another_run_or_an_old_directory_is_not_trusted(tmp_path, reach, capsys):
    for name in ("a", "b"):
        new_study(tmp_path / name, reach).ask()
    shutil.copy(tmp_path / "a" / "pending.json", tmp_path / "b" / "pending.json")
    assert journal.open_journal(tmp_path / "b") is None  # another run id (and state)
    (tmp_path / "a" / "pending.json").unlink()  # a run directory of an earlier version
    assert journal.open_journal(tmp_path / "a") is None
    for name in ("a", "b"):
        cli(capsys, "tell", tmp_path / name, 0, "-0.5")
        assert [t.reward for t in Study.load(tmp_path / name).trials] == [-0.5]


def test_a_live_study_sees_a_journal_tell(tmp_path, reach, capsys):
    study = new_study(tmp_path / "s", reach)
    number = study.ask().number
    cli(capsys, "tell", tmp_path / "s", number, "-0.25")  # another process, through pending.json
    with pytest.raises(ValueError, match=f"trial {number} is already finished"):
        study.tell(number, -0.5)
    assert study.ask().number == number + 1 and [t.reward for t in study.trials] == [-0.25]


# ---------------------------------------------------------------------- refusals, rollback
def test_journal_tells_refuse_what_study_tell_refuses_and_write_nothing(tmp_path, reach, capsys, monkeypatch):
    study = new_study(tmp_path / "s", reach)
    run = tmp_path / "s"
    number = study.ask().number
    rollouts = (run / "rollouts.jsonl").read_bytes()
    short = tmp_path / "short.csv"
    short.write_text("phase,q0,q1,q2\n0.0,1,2,3\n")
    for args, message in [([number + 5, "-1"], "trial 5 is unknown"),
                          ([number, "-1", "--info", '{"distance_m": "far"}'], "info['distance_m'] is the metric"),
                          ([number, "-1", "--info", '{"spread": NaN}'], "info['spread'] is nan"),
                          ([number, "1e200"], "magnitude at most 1e+150"),
                          ([number, "-1", "--executed", short], "1 rows, but trial 0 was asked with 20")]:
        assert main(["tell", str(run), *map(str, args)]) == 2
        assert message in capsys.readouterr().err
    with pytest.raises(ValueError, match="info must hold JSON values only"):
        journal.tell(run, number, -1.0, {"x": object()})
    assert (run / "rollouts.jsonl").read_bytes() == rollouts
    real = os.write

    def full_disk(fd, data):
        if os.readlink(f"/proc/self/fd/{fd}").endswith("/rollouts.jsonl"):
            monkeypatch.setattr(run_directory_module.os, "write", real)
            real(fd, bytes(data)[:40])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(run_directory_module.os, "write", full_disk)
    assert main(["tell", str(run), str(number), "-1"]) == 2
    assert "No space left" in capsys.readouterr().err
    assert (run / "rollouts.jsonl").read_bytes() == rollouts  # rolled back
    cli(capsys, "tell", run, number, "-1")
    assert [t.reward for t in Study.load(run).trials] == [-1.0]


# ---------------------------------------------------------------------- the same output
def test_status_and_trials_from_the_files_match_the_loaded_study(tmp_path, reach, capsys):
    study = new_study(tmp_path / "s", reach)
    run = tmp_path / "s"
    for reward in (-0.3, None, -0.1):
        number = study.ask().number
        if reward is None:
            cli(capsys, "tell", run, number, "--fail", "e-stop")
        else:
            cli(capsys, "tell", run, number, repr(reward), "--info", json.dumps({"distance_m": -reward}))
    study.ask(2)
    cli(capsys, "tell", run, 3, "-0.05")  # one told since the last ask, one pending
    files, loaded = journal.open_journal(run), Study.load(run, read_only=True)
    assert files is not None
    columns = TRIAL_COLUMNS[:4] + ("distance_m",) + TRIAL_COLUMNS[4:]
    for fmt in ("table", "csv", "json"):
        assert format_rows(trial_rows(files), columns, fmt) == format_rows(trial_rows(loaded), columns, fmt)
    assert study_summary(files) == study_summary(loaded)
    fast = [cli(capsys, *command, run) for command in (["status"], ["status", "--json"], ["trials"])]
    (run / "pending.json").unlink()  # the same commands through Study.load
    assert [cli(capsys, *command, run) for command in (["status"], ["status", "--json"], ["trials"])] == fast
    assert "pending: 4" in fast[0] and "best: trial 3 (search), reward -0.05" in fast[0]


def test_the_package_reads_its_version_only_when_asked():
    code = ("import sys, torchlatent; loaded = 'importlib.metadata' in sys.modules; "
            "from importlib.metadata import version; assert torchlatent.__version__ == version('torchlatent'); "
            "print(loaded)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "False\n"
