"""The commit rule under faults: each write of a tell failing in turn, and random sequences of
ask / tell / fail / kill / reopen against a model of the study (hypothesis)."""

import csv
import errno
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import torchlatent.study.run_directory as run_directory_module
from torchlatent import Study
from torchlatent.tasks import PointReachTask

N_DEMOS = 5


@pytest.fixture(scope="module")
def reach():
    task = PointReachTask()
    demos = task.demonstrations(N_DEMOS, n_steps=10, seed=0)
    return demos, [task.reward(d) for d in demos]


def new_study(path, reach):
    demos, rewards = reach
    return Study.create(path, demos, rewards, method="cmaes", popsize=3, n_seed=2, seed=0, n_basis=4)


def arm(monkeypatch, call: str, name: str):
    """Make the next ``os.<call>`` (write or fsync) on a file called ``name`` fail; a write
    first writes half of its bytes (a full disk)."""
    real = getattr(os, call)

    def failing(fd, *args):
        if os.readlink(f"/proc/self/fd/{fd}").endswith("/" + name):
            monkeypatch.setattr(run_directory_module.os, call, real)
            if call == "write":
                real(fd, bytes(args[0])[: len(args[0]) // 2])
            raise OSError(errno.ENOSPC if call == "write" else errno.EIO, f"injected {call} failure")
        return real(fd, *args)

    monkeypatch.setattr(run_directory_module.os, call, failing)


def check_files(path, confirmed: dict) -> None:
    """The study in ``path`` holds exactly the ``confirmed`` trials (number -> reward), once each,
    in rollouts.jsonl and in history.csv."""
    study = Study.load(path)
    assert {t.number: t.reward for t in study.trials} == confirmed
    assert len(study.trials) == len(confirmed)
    assert len((path / "rollouts.jsonl").read_bytes().splitlines()) == len(confirmed)
    with (path / "history.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["phase"] != "demo"]
    assert {int(r["rollout"]) for r in rows} == set(confirmed) and len(rows) == len(confirmed)
    complete = {int(r["rollout"]): float(r["reward"]) for r in rows if r["state"] != "failed"}  # failed: empty
    assert complete == {n: confirmed[n] for n in complete}


FAULTS = [("write", "rollouts.jsonl"), ("fsync", "rollouts.jsonl"), ("write", "history.csv"),
          ("fsync", "history.csv"), ("write", "method_state.pt.tmp"), ("fsync", "method_state.pt.tmp")]


@pytest.mark.parametrize("retell", [True, False], ids=["retell", "reopen"])
@pytest.mark.parametrize("call, name", FAULTS, ids=[f"{c}-{n}" for c, n in FAULTS])
def test_each_write_of_a_tell_failing_in_turn(tmp_path, reach, monkeypatch, call, name, retell):
    study = new_study(tmp_path / "s", reach)
    confirmed = {}
    for k in range(5):
        trial = study.ask()
        reward = -0.1 * (k + 1)
        if k == 2:
            arm(monkeypatch, call, name)
            try:
                study.tell(trial.number, reward)
                confirmed[trial.number] = reward
            except OSError:
                if not retell:
                    study = Study.load(tmp_path / "s")  # a new process
                    assert [t.number for t in study.pending] == [trial.number]
            else:
                continue
        study.tell(trial.number, reward)
        confirmed[trial.number] = reward
    check_files(tmp_path / "s", confirmed)


OPS = st.sampled_from(["ask", "tell", "fail", "retell", "kill_torn", "kill_after_commit", "reopen"])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(OPS, min_size=1, max_size=14), rewards=st.lists(st.floats(-10, 0), min_size=14, max_size=14))
def test_random_sequences_match_a_model_of_the_study(tmp_path_factory, reach, ops, rewards):
    path = tmp_path_factory.mktemp("study") / "s"
    study = new_study(path, reach)
    pending, finished, asked = [], {}, 0  # the model: pending numbers, number -> reward, trials asked

    for op, reward in zip(ops, rewards):
        if op == "ask":
            trial = study.ask()
            if not pending:
                pending.append(asked)
                asked += 1
            assert trial.number == pending[0]
        elif op in ("tell", "fail") and pending:
            number = pending.pop(0)
            told = study.tell(number, reward) if op == "tell" else study.fail(number, "gripper")
            finished[number] = told.reward
        elif op in ("tell", "retell"):
            number = next(iter(finished), asked)  # a finished or an unknown trial: refused, nothing written
            with pytest.raises(ValueError, match="already finished|unknown"):
                study.tell(number, reward)
        elif op == "kill_torn" and pending:  # the process dies mid-append: a torn tail, not a trial
            with (path / "rollouts.jsonl").open("ab") as f:
                f.write(b'{"rollout": %d, "phase": "se' % pending[0])
            study = Study.load(path)
        elif op == "kill_after_commit" and pending:  # dies after the commit, before the derived writes
            number = pending.pop(0)

            def die(*args):
                raise KeyboardInterrupt

            study.storage.record = die
            with pytest.raises(KeyboardInterrupt):
                study.tell(number, reward)
            finished[number] = reward
            study = Study.load(path)
        elif op == "reopen":
            study = Study.load(path)
        assert {t.number: t.reward for t in study.trials} == finished
        assert [t.number for t in study.pending] == pending
    check_files(path, finished)
