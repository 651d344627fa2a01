import io
import json
import os
import threading
import time
import warnings
from pathlib import Path

import pytest
import torch

from torchlatent import load_checkpoint, optimize, run_latent_bo
from torchlatent.cli import main
from torchlatent.cli.config import load_config
from torchlatent.cli.runner import run_experiment, suggest_next
from torchlatent.primitives.io import save_demonstrations
from torchlatent.study.records import read_history_csv
from torchlatent.tasks import FeedingTask, InteractiveTask, PointReachTask
from torchlatent.tasks.base import StopRun

CUSTOM = "experiments/configs/custom_task.yaml"


def small_custom(tmp_path, **extra):
    overrides = [f"output.dir={tmp_path / 'run'}", "budget=4", "method.n_seed=4", "task.n_demos=12",
                 "method.mi_gplvm.latent_dim=2", "output.plots=false"]
    return load_config(CUSTOM, overrides + [f"{k}={v}" for k, v in extra.items()])


def test_user_task_named_in_yaml_runs_end_to_end(tmp_path):
    summary = run_experiment(small_custom(tmp_path), progress=False)
    assert summary["n_rollouts"] == 8 and summary["best_distance_m"] is not None
    rows = read_history_csv(tmp_path / "run" / "history.csv")
    assert [r["phase"] for r in rows].count("demo") == 12


def test_cli_runs_the_user_task(tmp_path, capsys):
    assert main(["run", CUSTOM, f"output.dir={tmp_path / 'cli'}", "budget=2", "method.n_seed=3",
                 "task.n_demos=10", "method.mi_gplvm.latent_dim=2", "--quiet"]) == 0
    assert "results in" in capsys.readouterr().out


@pytest.mark.parametrize(
    "override, match",
    [("task.target=nosuchmodule:Task", "cannot import module"),
     ("task.target=experiments.examples.reach_task:Nope", "has no attribute"),
     ("task.options={speed: 3}", "task.options")],
)
def test_bad_user_task(tmp_path, override, match):
    key, value = override.split("=", 1)
    with pytest.raises(ValueError, match=match):
        run_experiment(small_custom(tmp_path, **{key: value}), progress=False)


def stopped_after(tmp_path, n):
    """A custom run stopped (StopRun) when it asks for rollout n; returns the run directory."""
    import experiments.examples.reach_task as module

    original, calls = module.ReachTask.rollout, {"n": 0}

    def stopping(self, trajectory):
        if calls["n"] == n:
            raise StopRun("operator left")
        calls["n"] += 1
        return original(self, trajectory)

    module.ReachTask.rollout = stopping
    try:
        with pytest.raises(StopRun):
            run_experiment(small_custom(tmp_path), progress=False)
    finally:
        module.ReachTask.rollout = original
    return tmp_path / "run"


def test_suggest_is_the_rollout_the_run_executes_next(tmp_path):
    run_dir = stopped_after(tmp_path, 5)
    jsonl = run_dir / "rollouts.jsonl"
    before = jsonl.read_bytes()
    suggested = suggest_next(run_dir)
    assert jsonl.read_bytes() == before  # nothing executed or written
    run_experiment(small_custom(tmp_path), resume=True, progress=False)
    lines = jsonl.read_text().splitlines()
    assert len(lines) == 8
    assert torch.equal(suggested, torch.tensor(json.loads(lines[5])["commanded"], dtype=torch.float64))
    assert suggest_next(run_dir) is None


def test_cli_suggest_prints_a_trajectory(tmp_path, capsys):
    run_dir = stopped_after(tmp_path, 3)
    assert main(["suggest", str(run_dir), "--out", str(tmp_path / "next.csv")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "phase,q0,q1,q2" and len(out) == 81
    assert (tmp_path / "next.csv").read_text().splitlines() == out
    assert torch.allclose(torch.tensor([float(v) for v in out[1].split(",")[1:]], dtype=torch.float64),
                          suggest_next(run_dir)[0], atol=0, rtol=0)


def test_checkpoint_of_a_run(tmp_path):
    run_experiment(small_custom(tmp_path), progress=False)
    model, bo = load_checkpoint(tmp_path / "run" / "model.pt")
    assert bo.train_X.shape == (8, 2)
    weights, paths = model.decode(bo.suggest())
    assert paths.shape == (1, 80, 3)
    torch.save({"x": 1}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="not a torchlatent checkpoint"):
        load_checkpoint(tmp_path / "bad.pt")


class FlakyTask(PointReachTask):
    """Raises on every third rollout."""

    def __init__(self):
        super().__init__()
        self.calls = 0

    def rollout(self, trajectory):
        self.calls += 1
        if self.calls % 3 == 0:
            raise ConnectionError("robot did not answer")
        return super().rollout(trajectory)


def test_failing_rollouts_are_recorded_and_the_run_goes_on():
    task = FlakyTask()
    demos = task.demonstrations(12, n_steps=40)
    with pytest.warns(RuntimeWarning, match="robot did not answer"):
        history = run_latent_bo(task, demos, 5, latent_dim=2, n_seed=4, progress=False)
    failed = [r for r in history.records if r.info.get("failed")]
    assert len(failed) == 3 and len(history.records) == 9
    worst = min(history.demo_rewards.min().item(), *(r.reward for r in history.records if not r.info.get("failed")))
    assert failed[0].reward <= worst + 1e-12 and "ConnectionError" in failed[0].info["error"]


def test_failure_stops_the_run_when_asked():
    task = FlakyTask()
    with pytest.raises(ConnectionError):
        optimize(task, task.demonstrations(12, n_steps=40), "mi-gplvm", 5, n_seed=4, on_failure="stop",
                 latent_dim=2, progress=False)


def test_failed_rollouts_in_history_csv(tmp_path, monkeypatch):
    import experiments.examples.reach_task as module

    calls = {"n": 0}
    original = module.ReachTask.rollout

    def flaky(self, trajectory):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("gripper fault")
        return original(self, trajectory)

    monkeypatch.setattr(module.ReachTask, "rollout", flaky)
    with pytest.warns(RuntimeWarning):
        summary = run_experiment(small_custom(tmp_path), progress=False)
    rows = read_history_csv(tmp_path / "run" / "history.csv")
    assert [r["error"] for r in rows if r["phase"] != "demo"][1] == "RuntimeError: gripper fault"
    assert summary["n_failed_rollouts"] == 1


def test_interactive_executor_with_scripted_input(tmp_path):
    answers = iter(["-0.5", "not a number", "-0.25"])
    shown = io.StringIO()
    task = InteractiveTask(tmp_path, reward=lambda path: -1.0, dof_names=["x", "y", "z"],
                           input_fn=lambda prompt: next(answers), output=shown)
    trajectory = torch.zeros(5, 3, dtype=torch.float64)
    first = task.rollout(trajectory)
    second = task.rollout(trajectory + 1)
    assert (first.reward, second.reward) == (-0.5, -0.25)
    assert (tmp_path / "rollout_000.csv").read_text().startswith("phase,x,y,z")
    assert "not a finite number" in shown.getvalue()
    assert task.reward(trajectory) == -1.0
    with pytest.raises(StopRun, match="no reward"):
        InteractiveTask(tmp_path, input_fn=lambda p: (_ for _ in ()).throw(EOFError())).rollout(trajectory)


class Robot(threading.Thread):
    """The robot side of the file exchange: waits for a request, then runs ``answer(stem, request_id)``."""

    def __init__(self, directory, number, answer):
        super().__init__(daemon=True)
        self.stem = directory / f"rollout_{number:03d}"
        self.answer = answer

    def run(self):
        request, trajectory = self.stem.with_suffix(".request"), self.stem.with_suffix(".csv")
        deadline = time.monotonic() + 30
        while (not trajectory.exists() or not request.exists()
               or request.stat().st_mtime_ns > trajectory.stat().st_mtime_ns):
            if time.monotonic() > deadline:
                return
            time.sleep(0.005)
        self.answer(self.stem, request.read_text().strip())


def answer_with(reward, executed=None):
    def answer(stem, request_id):
        if executed is not None:
            Path(f"{stem}.executed.csv").write_text(executed)
        tmp = stem.with_suffix(".reward.tmp")
        tmp.write_text(f"{request_id}\n{reward}\n")
        os.replace(tmp, stem.with_suffix(".reward"))
    return answer


def within(function, seconds=60):
    """function(), failing the test instead of hanging when it does not return in time."""
    result = {}

    def call():
        try:
            result["value"] = function()
        except BaseException as err:  # re-raised in the test's thread
            result["error"] = err

    worker = threading.Thread(target=call, daemon=True)
    worker.start()
    worker.join(seconds)
    if "error" in result:
        raise result["error"]
    assert "value" in result, "no answer was taken in time"
    return result["value"]


def rollout_within(task, trajectory, seconds=30):
    return within(lambda: task.rollout(trajectory), seconds)


def test_interactive_executor_reads_reward_and_executed_files(tmp_path):
    task = InteractiveTask(tmp_path, wait_for_files=True, poll_seconds=0.01, output=io.StringIO())
    robot = Robot(tmp_path, 0, answer_with(-0.125, "phase,q0,q1\n0,1,2\n1,3,4\n"))
    robot.start()
    rollout = rollout_within(task, torch.zeros(2, 2))
    assert rollout.reward == -0.125
    assert torch.equal(rollout.executed, torch.tensor([[1.0, 2.0], [3.0, 4.0]], dtype=torch.float64))
    assert rollout.info == {"file": str(tmp_path / "rollout_000.csv"), "request": f"{task.run_id}:0"}
    assert (tmp_path / "rollout_000.request").read_text() == f"{task.run_id}:0\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "rollout_000.csv", "rollout_000.executed.csv", "rollout_000.request", "rollout_000.reward"]


def test_interactive_exchange_goes_into_the_attached_run(tmp_path):
    task = InteractiveTask(wait_for_files=True, poll_seconds=0.01, output=io.StringIO())
    task.attach_run(tmp_path / "run", "run-a", first_rollout=3)
    Robot(tmp_path / "run" / "exchange", 3, answer_with(-0.5)).start()
    assert rollout_within(task, torch.zeros(2, 2)).info["request"] == "run-a:3"
    task.on_replay(None, None)  # a replayed rollout keeps the numbering in step
    Robot(tmp_path / "run" / "exchange", 5, answer_with(-0.25)).start()
    assert rollout_within(task, torch.zeros(2, 2)).reward == -0.25
    assert (tmp_path / "run" / "exchange" / "rollout_005.request").read_text() == "run-a:5\n"
    assert not (tmp_path / "rollouts").exists()
    given = InteractiveTask(tmp_path / "mine")
    given.attach_run(tmp_path / "run", "run-b")
    assert given.directory == tmp_path / "mine"  # a directory the user chose stays
    with pytest.raises(ValueError, match="run_id"):
        given.attach_run(tmp_path / "run", "two\nlines")
    with pytest.raises(ValueError, match="first_rollout"):
        given.attach_run(tmp_path / "run", "run-b", first_rollout=-1)


def test_interactive_ignores_the_reward_and_executed_files_of_an_earlier_run(tmp_path):
    exchange = tmp_path / "run" / "exchange"
    exchange.mkdir(parents=True)
    (exchange / "rollout_000.reward").write_text("old-run:0\n-9.0\n")
    (exchange / "rollout_000.executed.csv").write_text("phase,q0,q1\n0,7,7\n1,7,7\n")
    (exchange / "rollout_001.reward").write_text("-8.0\n")  # the format without an id
    old = time.time() - 60
    os.utime(exchange / "rollout_000.executed.csv", (old, old))
    task = InteractiveTask(wait_for_files=True, poll_seconds=0.01, output=io.StringIO())
    task.attach_run(tmp_path / "run", "new-run")

    def later(stem, request_id):
        time.sleep(0.2)
        answer_with(-0.5)(stem, request_id)

    Robot(exchange, 0, later).start()
    with pytest.warns(RuntimeWarning) as caught:
        first = rollout_within(task, torch.zeros(2, 2))
        Robot(exchange, 1, later).start()
        second = rollout_within(task, torch.ones(2, 2))
    messages = [str(w.message) for w in caught]
    assert (first.reward, second.reward) == (-0.5, -0.5)
    assert torch.equal(first.executed, torch.zeros(2, 2, dtype=torch.float64))  # not the stale 7s
    assert any("answers request 'old-run:0', not 'new-run:0': ignored as stale" in m for m in messages)
    assert any("answers request '-8.0', not 'new-run:1'" in m for m in messages)
    assert any("rollout_000.executed.csv is older than request new-run:0" in m for m in messages)


def test_interactive_waits_on_an_empty_or_half_written_reward_file(tmp_path):
    task = InteractiveTask(tmp_path, wait_for_files=True, poll_seconds=0.01, output=io.StringIO())
    seen = []

    def slow_writer(stem, request_id):
        reward_file = stem.with_suffix(".reward")
        for text in ("", request_id, f"{request_id}\n-0.", f"{request_id}\n-0.375\n"):
            with reward_file.open("w") as f:  # in place, no rename: the task must wait it out
                f.write(text)
            seen.append(text)
            time.sleep(0.002 if text.endswith("-0.") else 0.15)

    Robot(tmp_path, 0, slow_writer).start()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an incomplete answer is not stale: no warning
        rollout = rollout_within(task, torch.zeros(2, 2))
    assert rollout.reward == -0.375 and len(seen) == 4

    def no_final_newline(stem, request_id):
        stem.with_suffix(".reward.tmp").write_text(f"{request_id}\n-0.5")
        os.replace(stem.with_suffix(".reward.tmp"), stem.with_suffix(".reward"))

    Robot(tmp_path, 1, no_final_newline).start()
    assert rollout_within(task, torch.zeros(2, 2)).reward == -0.5  # taken once unchanged for a second


def test_interactive_ignores_an_answer_to_another_rollout(tmp_path):
    task = InteractiveTask(tmp_path, wait_for_files=True, poll_seconds=0.01, output=io.StringIO())
    task.attach_run(tmp_path, "run-c", first_rollout=1)
    (tmp_path / "rollout_001.reward").write_text("run-c:0\n-4.0\n")  # the id of the previous rollout

    def fix(stem, request_id):
        time.sleep(0.1)
        answer_with("not a number")(stem, request_id)
        time.sleep(0.1)
        answer_with(-0.75)(stem, request_id)

    Robot(tmp_path, 1, fix).start()
    with pytest.warns(RuntimeWarning) as caught:
        assert rollout_within(task, torch.zeros(2, 2)).reward == -0.75
    messages = [str(w.message) for w in caught]
    assert any("answers request 'run-c:0', not 'run-c:1'" in m for m in messages)
    assert any("the reward 'not a number' is not a number" in m for m in messages)
    (tmp_path / "rollout_002.reward").write_text("run-c:2\nnan\n")
    with pytest.raises(ValueError, match="rollout_002.reward: the reward 'nan' is not a finite number"):
        task.rollout(torch.zeros(2, 2))


def test_interactive_run_through_the_loop(tmp_path):
    reach = PointReachTask()
    demos = reach.demonstrations(10, n_steps=30)
    rewards = iter(str(-0.01 / (k + 1)) for k in range(100))
    task = InteractiveTask(tmp_path, reward=reach.reward, input_fn=lambda p: next(rewards), output=io.StringIO())
    history = run_latent_bo(task, demos, 2, latent_dim=2, n_seed=3, progress=False)
    assert [r.reward for r in history.records] == [-0.01 / (k + 1) for k in range(5)]
    assert len(list(tmp_path.glob("rollout_*.csv"))) == 5


def test_joint_space_feeding():
    task = FeedingTask(space="joint")
    demos = task.load_demonstrations()
    assert demos.shape == (50, 150, 7)
    cartesian = FeedingTask().load_demonstrations()
    assert torch.allclose(task.kinematics.position(demos), cartesian, atol=1e-7)
    rollout = task.rollout(demos[0])
    assert rollout.executed.shape == (150, 7) and rollout.info["tracking_error_m"] < 5e-3
    history = run_latent_bo(task, demos[:12], 1, latent_dim=2, n_seed=3, progress=False)
    assert history.records[0].weights.shape == (77,)



def test_interactive_run_asks_each_demo_reward_once_also_across_resume(tmp_path, monkeypatch):
    reach = PointReachTask()
    save_demonstrations(tmp_path / "demos.npz", reach.demonstrations(8, n_steps=30))
    asked = []

    def answer(prompt):
        asked.append(prompt)
        return str(-0.01 / len(asked))

    monkeypatch.setattr("builtins.input", answer)
    monkeypatch.setattr("sys.stdout", io.StringIO())
    overrides = ["task.name=custom", "task.target=torchlatent.tasks:InteractiveTask",
                 f"task.options={{directory: {tmp_path / 'rollouts'}}}", f"task.demos={tmp_path / 'demos.npz'}",
                 "task.n_demos=8", "method.mi_gplvm.latent_dim=2", "method.n_seed=3", "budget=2", "output.plots=false",
                 f"output.dir={tmp_path / 'run'}"]
    run_experiment(load_config(CUSTOM, overrides), progress=False)
    assert len(asked) == 8 + 5  # each demo once, then every rollout
    run_experiment(load_config(CUSTOM, overrides), resume=True, progress=False)
    assert len(asked) == 8 + 5  # a finished run, resumed: nothing asked again
    assert suggest_next(tmp_path / "run") is None and len(asked) == 13


def test_interactive_run_stopped_at_the_prompt_resumes_with_the_right_files(tmp_path, monkeypatch, capsys):
    reach = PointReachTask()
    save_demonstrations(tmp_path / "demos.npz", reach.demonstrations(8, n_steps=30))
    answers = [str(-0.01 * (k + 1)) for k in range(10)]  # 8 demos + 2 rollouts, then stdin closes
    asked = []

    def answer(prompt):
        asked.append(prompt)
        if not answers:
            raise EOFError
        return answers.pop(0)

    monkeypatch.setattr("builtins.input", answer)
    args = ["run", CUSTOM, "task.target=torchlatent.tasks:InteractiveTask",
            f"task.options={{directory: {tmp_path / 'rollouts'}}}", f"task.demos={tmp_path / 'demos.npz'}",
            "task.n_demos=8", "method.mi_gplvm.latent_dim=2", "method.n_seed=3", "budget=2", "output.plots=false",
            f"output.dir={tmp_path / 'run'}", "--quiet"]
    assert main(args) == 1
    assert "stopped: no reward" in capsys.readouterr().err
    assert len((tmp_path / "run" / "rollouts.jsonl").read_text().splitlines()) == 2
    first_files = {p.name: p.read_text() for p in (tmp_path / "rollouts").glob("*.csv")}
    assert sorted(first_files) == ["rollout_000.csv", "rollout_001.csv", "rollout_002.csv"]
    answers.extend(["-0.003", "-0.002", "-0.001"])
    assert main(args + ["--resume"]) == 0
    files = sorted(p.name for p in (tmp_path / "rollouts").glob("*.csv"))
    assert files == [f"rollout_{k:03d}.csv" for k in range(5)]
    assert (tmp_path / "rollouts" / "rollout_000.csv").read_text() == first_files["rollout_000.csv"]
    assert (tmp_path / "rollouts" / "rollout_002.csv").read_text() == first_files["rollout_002.csv"]
    rewards = [json.loads(line)["reward"] for line in (tmp_path / "run" / "rollouts.jsonl").read_text().splitlines()]
    assert rewards == [-0.09, -0.1, -0.003, -0.002, -0.001]


def reach_reward(trajectory):
    return PointReachTask().reward(trajectory)


def test_interactive_run_exchanges_files_inside_the_run_directory(tmp_path):
    reach = PointReachTask()
    save_demonstrations(tmp_path / "demos.npz", reach.demonstrations(8, n_steps=30))
    exchange = tmp_path / "run" / "exchange"
    config = load_config(CUSTOM, [
        "task.target=torchlatent.tasks:InteractiveTask", f"task.demos={tmp_path / 'demos.npz'}",
        f"task.options={{wait_for_files: true, poll_seconds: 0.01, reward: '{__name__}:reach_reward'}}",
        "task.n_demos=8", "method.mi_gplvm.latent_dim=2", "method.n_seed=3", "budget=2", "output.plots=false",
        f"output.dir={tmp_path / 'run'}"])

    def robot():
        for k in range(5):
            Robot(exchange, k, answer_with(-0.01 * (k + 1))).run()

    threading.Thread(target=robot, daemon=True).start()
    within(lambda: run_experiment(config, progress=False), 120)
    entries = [json.loads(line) for line in (tmp_path / "run" / "rollouts.jsonl").read_text().splitlines()]
    ids = [(exchange / f"rollout_{k:03d}.request").read_text().strip() for k in range(5)]
    assert [e["reward"] for e in entries] == [-0.01 * (k + 1) for k in range(5)]
    assert len({i.rsplit(":", 1)[0] for i in ids}) == 1 and [i.rsplit(":", 1)[1] for i in ids] == list("01234")
    assert not (tmp_path / "rollouts").exists()
