"""Study: the user's code drives (Python API and CLI), on disk, locked, crash-safe."""

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import torch

from torchlatent import Study
from torchlatent.cli import main
from torchlatent.tasks import FeedingTask, PointReachTask

FEEDING = "experiments/configs/feeding.yaml"


@pytest.fixture(scope="module")
def reach():
    task = PointReachTask()
    demos = task.demonstrations(14, n_steps=40, seed=0)
    rewards = [task.reward(d) for d in demos]
    return task, demos, rewards


def new_study(path, reach, method="mi-gplvm", **options):
    _, demos, rewards = reach
    options = {"latent_dim": 2, **options} if method in ("mi-gplvm", "gplvm") else options
    return Study.create(path, demos, rewards, method=method, n_seed=3, seed=0, n_trials=8, n_basis=5, **options)


def test_ask_tell_fail_and_reload(tmp_path, reach):
    task, _, _ = reach
    study = new_study(tmp_path / "s", reach)
    trial = study.ask()
    assert trial.number == 0 and trial.phase == "seed" and trial.trajectory.shape == (40, 3)
    assert study.ask().number == 0  # asked again while pending: the same motion
    study.tell(0, task.rollout(trial.trajectory).reward)
    batch = study.ask(2)
    assert [t.number for t in batch] == [1, 2]
    study.fail(1, "gripper fault")
    again = Study.load(tmp_path / "s")  # another process would see the same
    assert [t.number for t in again.pending] == [2]
    assert [t.state for t in again.trials] == ["complete", "failed"]
    assert again.trials[1].reward == min(min(reach[2]), again.trials[0].reward)
    assert torch.equal(again.ask().weights, batch[1].weights)
    with pytest.raises(ValueError, match="trial 0 is already finished"):
        again.tell(0, -1.0)
    with pytest.raises(ValueError, match="trial 7 is unknown"):
        again.tell(7, -1.0)
    with pytest.raises(ValueError, match="reward must be a finite number"):
        again.tell(2, float("inf"))
    with pytest.raises(ValueError, match=r"executed must have shape \(T >= 2, 3\)"):
        again.tell(2, -1.0, executed=torch.zeros(5, 2))
    again.tell(2, -0.5, executed=torch.zeros(5, 3), info={"note": np.float32(1.5)})
    assert study.best_trial is not None and Study.load(tmp_path / "s").trials[-1].info == {"note": 1.5}


def test_budget_and_peek(tmp_path, reach):
    task, _, _ = reach
    study = new_study(tmp_path / "s", reach, method="reps", batch=3)
    peeked = Study.load(tmp_path / "s", read_only=True).peek()
    for _ in range(8):
        trial = study.ask()
        if trial.number == 0:
            assert torch.equal(trial.weights, peeked.weights)
        study.tell(trial.number, task.rollout(trial.trajectory).reward)
    with pytest.raises(ValueError, match="whole budget of 8 trials"):
        study.ask()
    assert Study.load(tmp_path / "s", read_only=True).peek() is None


def test_proposals_do_not_depend_on_the_callers_torch_threads(reach):
    """A study's method computes on one thread, as the run loop does, whatever the caller set."""
    task, demos, rewards = reach
    histories = []
    for threads in (1, 2):
        torch.set_num_threads(threads)  # the autouse fixture restores it
        study = Study.create(None, demos, rewards, method="mi-gplvm-adaptive", n_seed=3, seed=0, n_trials=10,
                             n_basis=5, latent_dim=2, refit_every=3, refit_iter=10)
        for _ in range(10):
            trial = study.ask()
            study.tell(trial.number, task.rollout(trial.trajectory).reward)
        assert torch.get_num_threads() == threads
        histories.append(torch.stack([t.weights for t in study.trials]))
    assert torch.equal(*histories)


def test_every_study_call_runs_the_method_on_one_thread(tmp_path, reach, monkeypatch):
    """create, ask, ask_new, tell, fail, load (catching up) and peek compute on one thread; the
    caller's count comes back after each."""
    import torchlatent.study.study as study_module

    seen = []

    def recording(name, original):
        def call(*args, **kwargs):
            seen.append((name, torch.get_num_threads()))
            return original(*args, **kwargs)
        return call

    def spied(*args, **kwargs):
        method = recording("make_method", make_method)(*args, **kwargs)
        for name in ("ask", "tell", "load_state_dict"):
            setattr(method, name, recording(name, getattr(method, name)))
        return method

    make_method = study_module.make_method
    monkeypatch.setattr(study_module, "make_method", spied)
    task, _, _ = reach
    torch.set_num_threads(2)  # the autouse fixture restores it
    study = new_study(tmp_path / "s", reach, method="reps", batch=3)
    first, second = study.ask(2)
    study.tell(first.number, task.rollout(first.trajectory).reward)
    study.fail(second.number, "gripper fault")
    study.tell(study.ask_new().number, -1.0)
    Study.load(tmp_path / "s").ask()  # a new process's view: load_state_dict, then ask
    Study.load(tmp_path / "s", read_only=True).peek()
    assert torch.get_num_threads() == 2
    assert {name for name, _ in seen} == {"make_method", "ask", "tell", "load_state_dict"}
    assert all(threads == 1 for _, threads in seen), seen


def test_studies_in_memory_need_no_directory(reach):
    task, demos, rewards = reach
    study = Study.create(None, demos, rewards, method="cmaes", n_basis=5, popsize=3)
    trial = study.ask()
    study.tell(trial.number, task.rollout(trial.trajectory).reward)
    assert study.n_finished == 1


def shell_rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]


@pytest.mark.parametrize("method, n_trials", [("mi-gplvm", 16), ("reps", 16),
                                              pytest.param("mi-gplvm", 40, marks=pytest.mark.slow),
                                              pytest.param("reps", 40, marks=pytest.mark.slow)])
def test_cli_study_ask_tell_gives_the_run_rows_bit_for_bit(tmp_path, method, n_trials, capsys):
    common = [f"method.name={method}", "task.n_demos=20", "method.n_seed=4", f"budget={n_trials - 4}",
              "output.plots=false", "method.mi_gplvm.latent_dim=2", "method.reps.batch=5"]
    assert main(["run", FEEDING, *common, f"output.dir={tmp_path / 'run'}", "--quiet"]) == 0
    assert main(["study", FEEDING, *common, f"output.dir={tmp_path / 'study'}"]) == 0
    task = FeedingTask()
    study_dir = str(tmp_path / "study")
    for _ in range(n_trials):
        capsys.readouterr()
        assert main(["ask", study_dir, "--out", str(tmp_path / "next.csv")]) == 0
        number = int(capsys.readouterr().out.split()[0])
        with open(tmp_path / "next.csv") as f:
            rows = list(csv.reader(f))[1:]
        trajectory = torch.tensor([[float(v) for v in row[1:]] for row in rows], dtype=torch.float64)
        rollout = task.rollout(trajectory)  # the "robot"
        np.savetxt(tmp_path / "executed.csv", rollout.executed.numpy(), delimiter=",", header="q0,q1,q2",
                   comments="")
        assert main(["tell", study_dir, str(number), repr(rollout.reward), "--executed",
                     str(tmp_path / "executed.csv")]) == 0  # distance and score: from the executed path
    assert shell_rows(tmp_path / "study" / "history.csv") == shell_rows(tmp_path / "run" / "history.csv")
    capsys.readouterr()
    assert main(["status", study_dir]) == 0
    out = capsys.readouterr().out
    assert f"{n_trials} finished (0 failed) of {n_trials} trials" in out and "pending: none" in out
    assert main(["ask", study_dir]) == 2  # the budget is spent


@pytest.mark.parametrize(
    "args, message",
    [(["tell", "RUN", "99", "-1.0"], "trial 99 is unknown"),
     (["tell", "RUN", "0", "nan"], "reward must be a finite number"),
     (["tell", "RUN", "0", "abc"], "reward must be a number"),
     (["tell", "RUN", "0", "-1", "--info", "[1]"], "--info must be a JSON object"),
     (["status", "NOWHERE"], "holds no study")],
)
def test_cli_study_errors_are_one_line_and_write_nothing(tmp_path, reach, capsys, args, message):
    new_study(tmp_path / "s", reach).ask()
    before = (tmp_path / "s" / "rollouts.jsonl").read_bytes()
    args = [a.replace("RUN", str(tmp_path / "s")).replace("NOWHERE", str(tmp_path / "none")) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert (tmp_path / "s" / "rollouts.jsonl").read_bytes() == before


def test_external_study_from_files(tmp_path, reach, capsys):
    _, demos, rewards = reach
    np.save(tmp_path / "demos.npy", demos.numpy())
    np.save(tmp_path / "rewards.npy", np.array(rewards))
    args = ["study", FEEDING, "task.name=external", f"task.demos={tmp_path / 'demos.npy'}", "task.n_demos=14",
            f"task.demo_rewards={tmp_path / 'rewards.npy'}", "method.n_seed=3", "method.mi_gplvm.latent_dim=2",
            "method.n_basis=5", f"output.dir={tmp_path / 'ext'}"]
    assert main(args) == 0
    assert main(["ask", str(tmp_path / "ext"), "--n", "2", "--out", str(tmp_path / "t.csv")]) == 0
    lines = capsys.readouterr().out.strip().splitlines()[-2:]
    assert [line.split()[:2] for line in lines] == [["0", "seed"], ["1", "seed"]]
    assert (tmp_path / "t_0.csv").is_file() and (tmp_path / "t_1.csv").is_file()
    header = (tmp_path / "ext" / "history.csv").read_text().splitlines()[0]
    assert header == "method,seed,rollout,phase,reward,wall_time_s,error,state"  # no task metrics
    assert main(["run", FEEDING, "task.name=external", f"task.demos={tmp_path / 'demos.npy'}",
                 f"task.demo_rewards={tmp_path / 'rewards.npy'}", f"output.dir={tmp_path / 'x'}"]) == 2


TELLER = textwrap.dedent("""
    import sys
    from torchlatent import Study
    from torchlatent.tasks import PointReachTask
    task = PointReachTask()
    study = Study.load(sys.argv[1])
    print("ready", flush=True)
    while True:
        trial = study.ask()
        study.tell(trial.number, task.rollout(trial.trajectory).reward)
        print(trial.number, flush=True)
""")


def test_sigkill_during_tells_loses_nothing_confirmed(tmp_path, reach):
    _, demos, rewards = reach
    Study.create(tmp_path / "s", demos, rewards, method="reps", n_basis=5, batch=3, seed=0)
    script = tmp_path / "teller.py"
    script.write_text(TELLER)
    confirmed = []
    for delay in (0.05, 0.5, 1.0, 2.0):  # after the imports: kills land at different points of a tell
        proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "s")], stdout=subprocess.PIPE,
                                text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        confirmed += [int(n) for n in out.split()]
        study = Study.load(tmp_path / "s")  # loads cleanly after every kill
        numbers = [t.number for t in study.trials]
        assert set(confirmed) <= set(numbers) and len(numbers) == len(set(numbers))
    assert confirmed, "no tell finished before the kills"
    trial = study.ask()
    study.tell(trial.number, -1.0)
    assert [t.number for t in Study.load(tmp_path / "s").trials] == list(range(len(study.trials)))


def test_concurrent_tells_never_lose_or_duplicate(tmp_path, reach):
    study = new_study(tmp_path / "s", reach, method="reps", batch=4)
    numbers = [t.number for t in study.ask(4)]
    code = "import sys; from torchlatent.cli import main; sys.exit(main(['tell', sys.argv[1], sys.argv[2], '-0.5']))"
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "s"), str(n)]) for n in numbers]
    assert [p.wait() for p in procs] == [0, 0, 0, 0]
    trials = Study.load(tmp_path / "s").trials
    assert sorted(t.number for t in trials) == numbers


def test_a_crash_between_the_record_and_its_csv_row_is_repaired(tmp_path, reach):
    task, _, _ = reach
    study = new_study(tmp_path / "s", reach, method="reps", batch=3)
    for _ in range(3):
        trial = study.ask()
        study.tell(trial.number, task.rollout(trial.trajectory).reward)
    csv_path = tmp_path / "s" / "history.csv"
    complete = csv_path.read_text()
    csv_path.write_text(complete[: complete.rstrip("\n").rfind("\n") + 1] + "reps,0,2,sea")  # torn last row
    Study.load(tmp_path / "s")
    assert csv_path.read_text() == complete
    (tmp_path / "s" / "method_state.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="method_state.pt cannot be read"):
        Study.load(tmp_path / "s")


@pytest.mark.parametrize("method", ["mi-gplvm", "bo-full", "turbo-full", "mi-gplvm-adaptive", "mi-gplvm-hybrid"])
def test_a_batch_larger_than_the_seed_trials_left_hands_out_the_seeds_first(tmp_path, reach, method):
    task, _, _ = reach
    study = new_study(tmp_path / "s", reach, method=method)  # 3 seed trials, budget 8
    seeds = study.ask(5)  # no reward yet: the surrogate cannot propose, so the seed trials alone
    assert [(t.number, t.phase) for t in seeds] == [(0, "seed"), (1, "seed"), (2, "seed")]
    assert [t.number for t in study.ask(5)] == [0, 1, 2]  # asked again: the same pending trials
    with pytest.raises(ValueError, match=r"can propose no new trial before trials \[0, 1, 2\] are told"):
        study.ask_new()
    for trial in seeds[:2]:
        study.tell(trial.number, task.rollout(trial.trajectory).reward)
    batch = Study.load(tmp_path / "s").ask(5)  # two rewards in: the pending seed, then search trials
    assert [(t.number, t.phase) for t in batch] == [(2, "seed"), (3, "search"), (4, "search"), (5, "search"),
                                                   (6, "search")]


def test_n_trials_search_budget_and_the_old_budget_keyword(tmp_path, reach):
    _, demos, rewards = reach
    common = dict(method="reps", n_seed=3, n_basis=5)
    counted = [Study.create(tmp_path / "all", demos, rewards, n_trials=8, **common),
               Study.create(tmp_path / "search", demos, rewards, search_budget=5, **common)]
    with pytest.warns(DeprecationWarning, match=r"budget=\.\.\.\) counts all trials, seed trials included; it is "
                                                 "named n_trials now"):
        counted.append(Study.create(tmp_path / "old", demos, rewards, budget=8, **common))
    for study in counted:
        again = Study.load(study.storage.path, read_only=True)
        assert (again.n_trials, again.budget, again.search_budget) == (8, 8, 5)  # study.json as before: "budget": 8
    assert Study.create(None, demos, rewards, **common).search_budget is None
    with pytest.raises(ValueError, match="give one of n_trials .* got n_trials and budget"):
        Study.create(tmp_path / "x", demos, rewards, n_trials=8, budget=8, **common)
    with pytest.raises(ValueError, match="search_budget must be >= 0"):
        Study.create(tmp_path / "x", demos, rewards, search_budget=-1, **common)
    from torchlatent.study.export import study_summary

    summary = study_summary(counted[1])
    assert (summary["n_trials"], summary["search_budget"], summary["budget"]) == (8, 5, 8)


def test_a_study_stored_before_an_option_existed_reloads_as_it_began(tmp_path, reach):
    new_study(tmp_path / "s", reach, method="mi-gplvm-hybrid", latent_dim=2, full_prior=3)
    spec_path = tmp_path / "s" / "study.json"
    spec = json.loads(spec_path.read_text())
    for key in ("full_fit_maxiter", "warm_full_prior"):  # as a version before these options wrote it
        del spec["options"][key]
    spec_path.write_text(json.dumps(spec))
    options = Study.load(tmp_path / "s").method.options
    assert options["full_fit_maxiter"] == 0 and options["warm_full_prior"] == 3
