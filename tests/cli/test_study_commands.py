"""The study subcommands as a lab uses them: any float reward, failed trials, trials / best /
status / plot of a study, a budget that grows, workers that want distinct trials, the user's
column names, truncated executed files, --version, help, logging."""

import csv
import json

import numpy as np
import pytest

from torchlatent import Study
from torchlatent.cli import main
from torchlatent.study.records import read_history_csv

NAMES = [f"panda_joint{j}" for j in range(1, 4)]


def write_demos(folder, n=20, steps=30, duration=2.5):
    """``n`` timed CSV demos (one table) with the user's joint names, and their rewards (.npy)."""
    rng = np.random.default_rng(0)
    rows, offsets = [], []
    for d in range(n):
        t = np.linspace(0.0, duration, steps)
        offset = rng.normal(0.0, 0.05, 3)
        offsets.append(offset)
        for tk in t:
            s = tk / duration
            rows.append([d, repr(float(tk)), *(repr(float(np.sin(s * (j + 1)) + offset[j])) for j in range(3))])
    demos = folder / "demos.csv"
    with demos.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["demo", "time", *NAMES])
        writer.writerows(rows)
    rewards = folder / "rewards.npy"
    np.save(rewards, -0.01 - 10.0 * np.array(offsets) ** 2 @ np.ones(3))  # the closer to the mean, the better
    return demos, rewards


def make_study(tmp_path, *extra):
    demos, rewards = write_demos(tmp_path)
    run = tmp_path / "robot"
    args = ["study", "experiments/configs/feeding.yaml", "task.name=external", f"task.demos={demos}",
            "task.n_demos=0", f"task.demo_rewards={rewards}", f"output.dir={run}", "method.name=reps",
            "method.n_seed=3", "method.n_basis=5", "budget=4", *extra]
    assert main(args) == 0
    return run


@pytest.fixture
def study_dir(tmp_path):
    return make_study(tmp_path)


def ask(run, capsys, *extra):
    capsys.readouterr()
    assert main(["ask", str(run), *extra]) == 0
    return capsys.readouterr().out.split()


# ---------------------------------------------------------------------- 1: any float reward
@pytest.mark.parametrize("spelling", ["-1.23e-05", "-1E-3", "-0.05", "-.5", "-7", "1e-3", "+2.5"])
def test_tell_takes_every_float_spelling(study_dir, capsys, spelling):
    number = ask(study_dir, capsys)[0]
    assert main(["tell", str(study_dir), number, spelling]) == 0
    assert Study.load(study_dir, read_only=True).trials[0].reward == float(spelling)


def test_tell_reward_option_and_refusals(study_dir, capsys):
    number = ask(study_dir, capsys)[0]
    assert main(["tell", str(study_dir), number, "--reward", "-2e-5"]) == 0
    number = ask(study_dir, capsys)[0]
    for bad, match in [("-inf", "finite number, got '-inf'; a trial that could not be executed is told with --fail"),
                       ("nan", "finite number"), ("abc", "reward must be a number, got 'abc'")]:
        assert main(["tell", str(study_dir), number, bad]) == 2
        assert match in capsys.readouterr().err
    assert main(["tell", str(study_dir), number, "-1", "--reward", "-2"]) == 2
    assert "give the reward once" in capsys.readouterr().err
    assert main(["tell", str(study_dir), number]) == 2
    assert Study.load(study_dir, read_only=True).n_finished == 1


# ---------------------------------------------------------------------- 5: failed trials
def test_tell_fail_writes_an_empty_reward_and_a_state(study_dir, capsys):
    first = ask(study_dir, capsys)[0]
    assert main(["tell", str(study_dir), first, "-0.02"]) == 0
    second = ask(study_dir, capsys)[0]
    assert main(["tell", str(study_dir), second, "-0.01", "--fail", "x"]) == 2
    assert "--fail takes no reward" in capsys.readouterr().err
    assert main(["tell", str(study_dir), second, "--fail", "unsafe: joint limit"]) == 0
    rows = [r for r in read_history_csv(study_dir / "history.csv") if r["phase"] != "demo"]
    assert [(r["state"], r["reward"], r["error"]) for r in rows] == [
        ("complete", -0.02, ""), ("failed", None, "unsafe: joint limit")]
    study = Study.load(study_dir, read_only=True)
    assert study.trials[1].state == "failed" and study.trials[1].reward < -0.02  # the method got the worst


# ---------------------------------------------------------------------- 2: outputs of a study
def test_trials_best_status_and_plot_of_a_study(study_dir, capsys, tmp_path):
    for reward in ("-0.03", "-0.001"):
        number = ask(study_dir, capsys)[0]
        assert main(["tell", str(study_dir), number, reward]) == 0
    number = ask(study_dir, capsys)[0]
    assert main(["tell", str(study_dir), number, "--fail", "e-stop"]) == 0
    ask(study_dir, capsys)  # one pending
    capsys.readouterr()
    assert main(["trials", str(study_dir), "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["number"], r["state"], r["reward"]) for r in rows] == [
        (0, "complete", -0.03), (1, "complete", -0.001), (2, "failed", None), (3, "pending", None)]
    assert main(["trials", str(study_dir), "--format", "csv"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "number,phase,state,reward,wall_time_s,error"
    assert lines[2].startswith("1,search,complete,-0.001,")
    assert main(["trials", str(study_dir)]) == 0
    assert capsys.readouterr().out.splitlines()[4].split()[:3] == ["3", "search", "pending"]
    out = tmp_path / "best.json"
    assert main(["best", str(study_dir), "--out", str(out)]) == 0
    assert "best: trial 1 (search), reward -0.001" in capsys.readouterr().out
    best = json.loads(out.read_text())
    assert best["trial"] == 1 and best["reward"] == -0.001 and np.array(best["trajectory"]).shape == (30, 3)
    assert main(["best", str(study_dir), "--out", str(tmp_path / "best.csv")]) == 0
    assert (tmp_path / "best.csv").read_text().splitlines()[0] == "time," + ",".join(NAMES)
    assert main(["best", str(study_dir), "--out", str(study_dir / "x.json")]) == 2
    assert "lies in the run directory" in capsys.readouterr().err
    assert main(["status", str(study_dir), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["best_trial"] == 1 and summary["n_failed_rollouts"] == 1 and summary["pending"] == [3]
    assert main(["plot", str(study_dir)]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(study_dir / "summary.json"), str(study_dir / "plots" / "learning_curve.png")]
    assert json.loads((study_dir / "summary.json").read_text())["best_reward"] == -0.001


def test_suggest_names_the_trial(study_dir, capsys):
    capsys.readouterr()
    assert main(["suggest", str(study_dir)]) == 0
    captured = capsys.readouterr()
    assert "trial 0 (search), not asked yet" in captured.err
    assert captured.out.splitlines()[0] == "time," + ",".join(NAMES)


# ---------------------------------------------------------------------- 3: a budget that grows
def test_budget_extends_from_the_cli_and_python(study_dir, capsys):
    for _ in range(7):
        number = ask(study_dir, capsys)[0]
        assert main(["tell", str(study_dir), number, "-0.05"]) == 0
    assert main(["ask", str(study_dir)]) == 2
    assert "whole budget of 7 trials" in capsys.readouterr().err
    assert main(["study", str(study_dir), "--budget", "6"]) == 0
    assert "budget 6 search trials (9 trials in all, 7 asked)" in capsys.readouterr().out
    assert ask(study_dir, capsys)[0] == "7"
    assert main(["study", str(study_dir), "--budget", "5"]) == 2
    assert "a budget only grows" in capsys.readouterr().err
    study = Study.load(study_dir)
    assert study.extend(3) == 12 and Study.load(study_dir, read_only=True).budget == 12


# ---------------------------------------------------------------------- 6: several workers
def test_ask_new_gives_each_worker_its_own_trial(study_dir, capsys):
    assert ask(study_dir, capsys)[0] == "0"
    assert ask(study_dir, capsys)[0] == "0"  # the default: re-ask the pending trial
    assert ask(study_dir, capsys, "--new")[0] == "1"
    assert ask(study_dir, capsys, "--new", "--n", "2")[0::2] == ["2", "3"]
    study = Study.load(study_dir, read_only=True)
    weights = [t.weights for t in study.pending]
    assert len(weights) == 4 and all(not (a == b).all() for i, a in enumerate(weights) for b in weights[i + 1:])
    assert main(["ask", str(study_dir), "--new", "--n", "5"]) == 2
    assert "leaves 3 new trials, not 5" in capsys.readouterr().err


# ---------------------------------------------------------------------- 7, 8: the user's columns
def test_ask_writes_the_users_columns_and_duration(study_dir, capsys, tmp_path):
    study = Study.load(study_dir, read_only=True)
    assert len(study.data) == 20  # task.n_demos=0: all demos of the file
    out = tmp_path / "next.csv"
    number = ask(study_dir, capsys, "--out", str(out))[0]
    lines = out.read_text().splitlines()
    assert lines[0] == "time," + ",".join(NAMES) and len(lines) == 31
    assert float(lines[1].split(",")[0]) == 0.0 and float(lines[-1].split(",")[0]) == pytest.approx(2.5)
    truncated = tmp_path / "short.csv"
    truncated.write_text("\n".join(lines[:15]) + "\n")
    assert main(["tell", str(study_dir), number, "-0.01", "--executed", str(truncated)]) == 2
    assert "14 rows, but trial 0 was asked with 30 (a truncated file?)" in capsys.readouterr().err
    assert main(["tell", str(study_dir), number, "-0.01", "--executed", str(out)]) == 0
    assert Study.load(study_dir, read_only=True).trials[0].executed.shape == (30, 3)


def test_n_demos_default_is_every_demo():
    from torchlatent.cli.config import load_config

    assert load_config()["task"]["n_demos"] == 0


# ---------------------------------------------------------------------- 10, 11: conventions
def test_version_help_and_did_you_mean(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.startswith("torchlatent ")
    for command in ("ask", "tell", "study", "status", "trials", "best", "run", "sweep", "suggest", "render", "plot",
                    "demos"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        assert "example:\n  torchlatent " + command in text and "``" not in text
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "``" not in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["staus", "x"])
    assert "did you mean 'status'?" in capsys.readouterr().err


def test_trial_and_study_reprs(study_dir):
    study = Study.load(study_dir)
    trial = study.ask()
    assert repr(trial) == "Trial(number=0, phase='search', state='pending', trajectory=<(30, 3)>, weights=<(15,)>)"
    assert "finished=0, pending=1, budget=7" in repr(study)
    with pytest.raises(ValueError, match="got '-0.05' of type str"):
        study.tell(0, "-0.05")


# ---------------------------------------------------------------------- 3: a run that continues
def test_a_run_resumed_with_a_larger_budget_continues(tmp_path, capsys):
    run = tmp_path / "run"
    common = ["experiments/configs/feeding.yaml", "task.name=point-reach", "method.name=reps", "method.n_seed=3",
              "task.n_demos=12", "method.reps.batch=3", "output.plots=false", f"output.dir={run}"]
    assert main(["--quiet", "run", *common, "budget=2"]) == 0
    assert main(["--quiet", "run", "--resume", *common, "budget=5"]) == 0
    assert json.loads((run / "summary.json").read_text())["n_rollouts"] == 8
    assert Study.load(run, read_only=True).budget == 8
    assert main(["--quiet", "run", "--resume", *common, "budget=5"]) == 0  # the same budget: nothing to do
    capsys.readouterr()
    assert main(["--quiet", "run", "--resume", *common, "budget=4"]) == 2
    assert "different config" in capsys.readouterr().err


# ---------------------------------------------------------------------- 10, 11: warnings and logging
def test_an_option_of_an_unselected_method_is_warned_about(caplog):
    from torchlatent.cli.config import load_config, warn_unselected_options

    for overrides in (["method.name=reps", "method.mi_gplvm.kappa=2"], ["method.name=reps", "method.reps.epsilon=0.5"]):
        caplog.clear()
        with caplog.at_level("WARNING", logger="torchlatent"):
            warn_unselected_options(overrides, load_config("experiments/configs/feeding.yaml", overrides))
        warned = "override method.mi_gplvm.kappa=2 is ignored: method.name is 'reps'" in caplog.text
        assert warned == ("kappa" in overrides[1]) and (warned or caplog.text == "")


def test_verbose_and_quiet_set_the_torchlatent_logger(study_dir, caplog):
    import logging

    assert main(["--quiet", "status", str(study_dir)]) == 0
    assert logging.getLogger("torchlatent").level == logging.WARNING
    assert main(["-v", "status", str(study_dir)]) == 0
    assert logging.getLogger("torchlatent").level == logging.DEBUG
    assert "status took" in caplog.text
    assert main(["status", str(study_dir)]) == 0
    assert logging.getLogger("torchlatent").level == logging.INFO


# ---------------------------------------------------------------------- 12: the study's figure
def test_study_figure_is_over_executions_with_named_goals(tmp_path):
    from torchlatent.cli.study_plots import study_figure

    demos = np.stack([np.stack([np.linspace(0, 1, 20) * (1 + 0.1 * k)] * 3, axis=1) for k in range(8)])
    study = Study.create(tmp_path / "s", demos, -np.linspace(0.1, 0.2, 8), method="reps", n_seed=3, n_basis=4,
                         n_trials=6, metric_names=("distance_m",), goals={"1cm": ("distance_m", 0.01)})
    for reward, distance in [(-0.05, 0.03), (-0.01, 0.008), (-0.02, 0.02)]:
        study.tell(study.ask().number, reward, info={"distance_m": distance})
    study.fail(study.ask().number, "e-stop")
    fig = study_figure(study)
    reward_ax, metric_ax = fig.axes
    assert reward_ax.lines[0].get_ydata().tolist() == [-0.05, -0.01, -0.01, -0.01]  # best so far, 4 executions
    assert metric_ax.get_ylabel() == "distance_m" and metric_ax.lines[0].get_ydata().tolist() == [0.03, 0.008,
                                                                                                  0.008, 0.008]
    assert [t.get_text() for t in metric_ax.texts] == ["1cm: distance_m < 0.01"]
    assert metric_ax.get_xlabel() == "executions (seed + search trials)"


def test_a_history_csv_of_an_earlier_version_keeps_its_columns(study_dir, capsys):
    path = study_dir / "history.csv"
    lines = path.read_text().splitlines()
    assert lines[0].endswith(",error,state")
    path.write_text("\n".join(line.rsplit(",", 1)[0] for line in lines) + "\n")  # no state column
    for command in (["-0.02"], ["--fail", "e-stop"]):
        number = ask(study_dir, capsys)[0]
        assert main(["tell", str(study_dir), number, *command]) == 0
    rows = list(csv.reader(path.open()))
    assert {len(row) for row in rows} == {len(rows[0])} and rows[0][-1] == "error"
    assert rows[-1][4] != "" and rows[-1][-1] == "e-stop"  # the old way: the worst reward written


# ---------------------------------------------------------------------- integrity 15: a failed study
def test_a_failed_study_leaves_no_directory_and_names_only_its_own_options(tmp_path, capsys, monkeypatch):
    demos, rewards = write_demos(tmp_path)
    few = tmp_path / "few.npy"
    np.save(few, np.zeros(3))
    run = tmp_path / "new" / "deeper" / "robot"

    def study(*extra):
        capsys.readouterr()
        code = main(["study", "experiments/configs/feeding.yaml", "task.name=external", f"task.demos={demos}",
                     "task.n_demos=0", f"output.dir={run}", "method.name=reps", "method.n_seed=3",
                     "method.n_basis=5", "budget=4", *extra])
        return code, capsys.readouterr().err

    assert study(f"task.demo_rewards={few}")[0] == 2  # refused before the directory is begun
    assert not (tmp_path / "new").exists()
    code, err = study(f"task.demo_rewards={rewards}", "method.name=mi-gplvm", "method.mi_gplvm.latent_dim=2",
                      f"warm_start=[{tmp_path}]")  # refused by Study.create, after the directory was begun
    assert code == 2 and "warm_start needs the study's context" in err
    assert not (tmp_path / "new").exists()

    def interrupted(*args, **kwargs):
        assert (run / "config.yaml").is_file()
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(Study, "create", interrupted)
        code, err = study(f"task.demo_rewards={rewards}")
    assert code == 130 and "--resume" not in err and not (tmp_path / "new").exists()
    (tmp_path / "new").mkdir()  # a parent of the user's stays
    assert study(f"task.demo_rewards={rewards}", "method.reps.epsilon=-1")[0] == 2
    assert study(f"task.demo_rewards={rewards}", f"warm_start=[{tmp_path}]")[0] == 2
    assert [p.name for p in tmp_path.joinpath("new").iterdir()] == []
    assert study(f"task.demo_rewards={rewards}")[0] == 0
    code, err = study(f"task.demo_rewards={rewards}")  # a study is there now
    assert code == 2 and "--resume" not in err and "--overwrite" not in err
    assert "already holds a study or run: choose another output.dir" in err
    assert f"torchlatent ask {run}" in err and f"torchlatent study {run} --budget N" in err
    assert Study.load(run, read_only=True).n_finished == 0  # the study that was there is untouched


# ---------------------------------------------------------------------- integrity 16: ask --n past the seeds
def test_ask_n_larger_than_the_seed_trials_left_hands_out_the_seeds(tmp_path, capsys):
    run = make_study(tmp_path, "method.name=bo-full", "budget=10")  # 3 seed trials
    capsys.readouterr()
    assert main(["ask", str(run), "--n", "10", "--out", str(tmp_path / "next.csv")]) == 0
    captured = capsys.readouterr()
    assert [line.split()[:2] for line in captured.out.splitlines()] == [["0", "seed"], ["1", "seed"], ["2", "seed"]]
    assert "3 of 10 trials: the search trials come once the seed trials are told" in captured.err
    assert (tmp_path / "next_2.csv").is_file()
    for number in ("0", "1"):
        assert main(["tell", str(run), number, "-0.02"]) == 0
    lines = ask(run, capsys, "--n", "4")
    assert lines[0::2] == ["2", "3", "4", "5"] and lines[1::2] == ["seed", "search", "search", "search"]


# ---------------------------------------------------------------------- integrity 21: flags after overrides
@pytest.mark.parametrize("argv", [["--quiet", "seed=3", "method.name=reps"], ["seed=3", "--quiet", "method.name=reps"],
                                  ["seed=3", "method.name=reps", "--quiet"]])
def test_flags_may_come_before_between_or_after_the_overrides(monkeypatch, capsys, argv):
    import torchlatent.cli.runner as runner

    calls = []
    monkeypatch.setattr(runner, "run_experiment", lambda config, **kwargs: calls.append((config, kwargs)) or {})
    assert main(["run", "experiments/configs/feeding.yaml", *argv]) == 0
    [(config, kwargs)] = calls
    assert (config["seed"], config["method"]["name"], kwargs["progress"]) == (3, "reps", False)


def test_study_budget_between_overrides_and_unknown_flags_after_them(tmp_path, capsys):
    run = make_study(tmp_path, "--budget", "6", "seed=2")
    study = Study.load(run, read_only=True)
    assert (study.budget, study.spec["seed"]) == (9, 2)
    with pytest.raises(SystemExit):
        main(["run", "experiments/configs/feeding.yaml", "seed=3", "--quite", "budget=2"])
    assert "unrecognized arguments: --quite" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["status", str(run), "seed=3"])
    assert "unrecognized arguments: seed=3" in capsys.readouterr().err


# ---------------------------------------------------------------------- integrity 23: a study made in Python
def test_suggest_and_tell_executed_on_a_study_created_from_python(tmp_path, capsys, caplog):
    from torchlatent.cli.runner import suggest_next

    demos = np.stack([np.stack([np.linspace(0, 1, 20) * (1 + 0.1 * k)] * 3, axis=1) for k in range(8)])
    run = tmp_path / "py"
    Study.create(run, demos, -np.linspace(0.1, 0.2, 8), method="reps", n_basis=4, n_trials=4,
                 metric_names=("distance_m",))
    assert not (run / "config.yaml").exists()
    capsys.readouterr()
    assert main(["suggest", str(run)]) == 0
    assert "trial 0 (search), not asked yet" in capsys.readouterr().err
    assert suggest_next(run).shape == (20, 3)
    out = tmp_path / "next.csv"
    number = ask(run, capsys, "--out", str(out))[0]
    with caplog.at_level("WARNING", logger="torchlatent"):
        assert main(["tell", str(run), number, "-0.02", "--executed", str(out)]) == 0
    assert "the metrics distance_m are not recorded" in caplog.text and "no config.yaml" in caplog.text
    assert """--info '{"distance_m": VALUE}'""" in caplog.text
    number = ask(run, capsys, "--out", str(out))[0]
    caplog.clear()
    with caplog.at_level("WARNING", logger="torchlatent"):
        assert main(["tell", str(run), number, "-0.01", "--executed", str(out), "--info",
                     '{"distance_m": 0.004}']) == 0
    assert caplog.text == ""
    study = Study.load(run, read_only=True)
    assert [t.info.get("distance_m") for t in study.trials] == [None, 0.004]
    assert study.trials[0].executed.shape == (20, 3)
    with pytest.raises(ValueError, match="holds no run or study"):
        suggest_next(tmp_path)


# ---------------------------------------------------------------------- 10: a config of an external study alone
def test_an_external_study_config_without_the_feeding_keys(tmp_path, capsys):
    demos, rewards = write_demos(tmp_path)
    config = tmp_path / "robot.yaml"  # no bowl, space, robot, n_demos, ...: only what an external study needs
    config.write_text(f"budget: 3\ntask:\n  name: external\n  demos: {demos}\n  demo_rewards: {rewards}\n"
                      f"method: {{name: reps, n_seed: 3, n_basis: 5}}\noutput: {{dir: {tmp_path / 'robot'}}}\n")
    run = tmp_path / "robot"
    assert main(["study", str(config)]) == 0
    assert Study.load(run, read_only=True).budget == 6 and len(Study.load(run, read_only=True).data) == 20
    (run / "config.yaml").write_text(config.read_text())  # the run's own copy as short (an older one, by hand)
    out = tmp_path / "next.csv"
    number = ask(run, capsys, "--out", str(out))[0]
    assert main(["tell", str(run), number, "-0.01", "--executed", str(out)]) == 0
    for command in (["status", str(run)], ["plot", str(run)], ["suggest", str(run)]):
        assert main(command) == 0
    # the feeding task's keys mean nothing to an external study: a robot or ee of the user's is not checked
    other = config.read_text().replace("  name: external\n", "  name: external\n  robot: my_arm.xml\n  ee: tool0\n"
                                       "  keep_level: 7.0\n").replace(f"dir: {run}", f"dir: {tmp_path / 'other'}")
    config.write_text(other)
    assert main(["study", str(config)]) == 0
    from torchlatent.cli.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="task.robot' must be wam, panda or an existing MJCF"):
        load_config(config, ["task.name=feeding"])
