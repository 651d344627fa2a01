import csv
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
import yaml

from torchlatent.cli import main
from torchlatent.cli.config import ConfigError, load_config
from torchlatent.cli.runner import run_experiment

FEEDING = "experiments/configs/feeding.yaml"


def test_overrides_are_applied_and_typed():
    config = load_config(FEEDING, ["seed=3", "task.bowl=[0.55,0.10,0.02]", "method.name=reps",
                                    "method.mi_gplvm.kappa=2"])
    assert config["seed"] == 3 and config["task"]["bowl"] == [0.55, 0.10, 0.02]
    assert config["method"]["name"] == "reps" and config["method"]["mi_gplvm"]["kappa"] == 2.0
    assert load_config(FEEDING)["method"]["mi_gplvm"]["latent_dim"] == 4
    assert load_config(FEEDING, ["method.reps.epsilon=1e-3"])["method"]["reps"]["epsilon"] == 1e-3  # YAML 1.1 string


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["sed=3"], "unknown config key 'sed'"),
        (["task.bowls=[1,2,3]"], "unknown config key 'task.bowls'"),
        (["seed=abc"], "'seed' must be an integer"),
        (["method.name=ppo"], "'method.name' must be one of"),
        (["task.bowl=[1,2]"], "'task.bowl' must be"),
        (["budget=0"], "'budget' must be >= 1"),
        (["seed"], "key=value"),
        (["task=1"], "'task' is a section"),
        (["method.mi_gplvm.mi_floor=2"], "option 'mi_floor' of method 'mi-gplvm' must be <= 1"),
        (["method.mi_gplvm.kappa=.inf"], "must be a finite number"),
        (["method.mi_gplvm.kappa=.nan"], "must be a finite number"),
        (["method.reps.epsilon=0"], "'method.reps.epsilon': option 'epsilon' of method 'reps' must be > 0"),
        (["method.reps.nope=1"], "unknown config key 'method.reps.nope'"),
        (["method.bo_full.acquisition=pi"], "'method.bo_full.acquisition': option 'acquisition' of method 'bo-full'"),
        (["sweep.seeds=[a,b]"], "'sweep.seeds' must list"),
        (["sweep.reps_epsilons=[0]"], "'sweep.reps_epsilons'"),
        (["sweep.workers=0"], "'sweep.workers'"),
        (["sweep.methods=[ppo]"], "'sweep.methods' has unknown method"),
    ],
)
def test_bad_overrides(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(FEEDING, overrides)


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("method:\n  nme: gplvm\n")
    with pytest.raises(ConfigError, match="unknown config key 'method.nme'"):
        load_config(bad)


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", FEEDING, "sed=1"], "unknown config key 'sed'"),
        (["run", "nope.yaml"], "does not exist"),
        (["run", FEEDING, "task.demos=missing.npz", "output.dir=OUT"], "task.demos"),
    ],
)
def test_cli_errors_are_one_line(args, message, capsys, tmp_path):
    args = [a.replace("OUT", str(tmp_path / "o")) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def tiny(tmp_path, method, **extra):
    overrides = [f"method.name={method}", "budget=3", "method.n_seed=3", "task.n_demos=12",
                 "method.mi_gplvm.latent_dim=2", "method.gplvm.latent_dim=2", "method.reps.batch=3",
                 "method.cmaes.popsize=3",
                 f"output.dir={tmp_path / method}"]
    return load_config(FEEDING, overrides + [f"{k}={v}" for k, v in extra.items()])


@pytest.mark.parametrize("method", ["mi-gplvm", "gplvm", "reps", "cmaes", "bo-full"])
def test_tiny_end_to_end_run_of_each_method(tmp_path, method):
    config = tiny(tmp_path, method)
    summary = run_experiment(config, progress=False)
    out = tmp_path / method
    with (out / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0].keys()) == ("method", "seed", "rollout", "phase", "reward", "distance_m", "score",
                                     "context_0", "context_1", "context_2", "wall_time_s", "error", "state")
    demo_rows = [r for r in rows if r["phase"] == "demo"]
    run_rows = [r for r in rows if r["phase"] != "demo"]
    assert len(demo_rows) == 12 and len(run_rows) == 6
    assert [int(r["rollout"]) for r in run_rows] == list(range(6))
    assert {r["method"] for r in rows} == {method}
    expected_phases = {"reps": {"search"}, "cmaes": {"search"}}.get(method, {"seed", "search"})
    assert {r["phase"] for r in run_rows} == expected_phases
    assert all(float(r["distance_m"]) >= 0 for r in run_rows)
    assert summary["n_rollouts"] == 6 and (out / "summary.json").exists()
    assert (out / "plots" / "learning_curve.png").stat().st_size > 0
    assert (out / "plots" / "paths_3d.png").stat().st_size > 0
    assert (out / "plots" / "latent.png").exists() == (method in ("mi-gplvm", "gplvm"))
    assert (out / "model.pt").exists() == (method in ("mi-gplvm", "gplvm"))
    assert json.loads((out / "summary.json").read_text())["method"] == method


def test_plot_command_redraws_a_run(tmp_path, capsys):
    run_experiment(tiny(tmp_path, "mi-gplvm"), progress=False)
    plots = tmp_path / "mi-gplvm" / "plots"
    for png in plots.iterdir():
        png.unlink()
    assert main(["plot", str(tmp_path / "mi-gplvm")]) == 0
    assert sorted(p.name for p in plots.iterdir()) == ["latent.png", "learning_curve.png", "paths_3d.png"]
    assert main(["plot", str(tmp_path)]) == 2


def test_existing_run_is_not_clobbered(tmp_path):
    config = tiny(tmp_path, "gplvm")
    run_experiment(config, progress=False)
    with pytest.raises(ConfigError, match="--resume"):
        run_experiment(config, progress=False)
    run_experiment(config, overwrite=True, progress=False)


def test_resume_with_other_config_is_refused(tmp_path):
    run_experiment(tiny(tmp_path, "gplvm"), progress=False)
    with pytest.raises(ConfigError, match="different config"):
        run_experiment(tiny(tmp_path, "gplvm", seed=5), resume=True, progress=False)
    # the sweep section shapes no single run: a sweep resumed with other workers or seeds continues it
    other_sweep = tiny(tmp_path, "gplvm", **{"sweep.workers": 1, "sweep.seeds": "[0,7]"})
    assert run_experiment(other_sweep, resume=True, progress=False)["method"] == "gplvm"
    # nor do the options of other methods (their defaults may change between versions)
    other_method = tiny(tmp_path, "gplvm", **{"method.mi_gplvm.kappa": 3.0})
    assert run_experiment(other_method, resume=True, progress=False)["method"] == "gplvm"
    with pytest.raises(ConfigError, match=r"different config \(method.gplvm.kappa: 1.0 -> 3.0\)"):
        run_experiment(tiny(tmp_path, "gplvm", **{"method.gplvm.kappa": 3.0}), resume=True, progress=False)
    with pytest.raises(ConfigError, match=r"method.n_seed: 3 -> 4"):  # the method's own keys still count
        run_experiment(tiny(tmp_path, "gplvm", **{"method.n_seed": 4}), resume=True, progress=False)


def test_a_run_stored_before_an_option_existed_resumes_only_as_it_began(tmp_path):
    config = tiny(tmp_path, "mi-gplvm-hybrid", **{"method.mi_gplvm_hybrid.latent_dim": 2, "budget": 1})
    run_experiment(config, progress=False)
    stored = tmp_path / "mi-gplvm-hybrid" / "config.yaml"
    text = yaml.safe_load(stored.read_text())
    for key in ("full_fit_maxiter", "warm_full_prior"):  # as a version before these options wrote it
        del text["method"]["mi_gplvm_hybrid"][key]
    stored.write_text(yaml.safe_dump(text, sort_keys=False))
    with pytest.raises(ConfigError, match=r"full_fit_maxiter: 0 -> 100"):
        run_experiment(config, resume=True, progress=False)
    old = tiny(tmp_path, "mi-gplvm-hybrid", **{"method.mi_gplvm_hybrid.latent_dim": 2, "budget": 1,
                                               "method.mi_gplvm_hybrid.full_fit_maxiter": 0,
                                               "method.mi_gplvm_hybrid.warm_full_prior": 0})
    assert run_experiment(old, resume=True, progress=False)["method"] == "mi-gplvm-hybrid"


def run_rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]


def test_sigkilled_run_resumes_to_the_same_rows(tmp_path):
    base = ["method.name=mi-gplvm", "task.name=point-reach", "task.bowl=[0.5,0.0,0.0]", "task.n_demos=20",
            "method.mi_gplvm.latent_dim=2", "method.n_seed=4", "budget=10", "output.plots=false"]
    reference = tmp_path / "reference"
    assert main(["run", FEEDING, *base, f"output.dir={reference}", "--quiet"]) == 0
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "torchlatent.cli", "run", FEEDING, *base, f"output.dir={killed}", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    jsonl = killed / "rollouts.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline:
        if jsonl.exists() and len(jsonl.read_text().splitlines()) >= 6:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    lines = jsonl.read_bytes().splitlines(keepends=True)
    n_done = len(lines)
    assert 6 <= n_done < 14, "the run finished before it could be killed"
    jsonl.write_bytes(b"".join(lines[:2] + [b"{not json\n"] + lines[3:]))  # a corrupted middle line
    assert main(["run", FEEDING, *base, f"output.dir={killed}", "--resume", "--quiet"]) == 2
    assert len(jsonl.read_bytes().splitlines()) == n_done  # left untouched, nothing re-executed
    jsonl.write_bytes(b"".join(lines) + lines[-1][:40])  # the original, plus a torn last line
    assert main(["run", FEEDING, *base, f"output.dir={killed}", "--resume", "--quiet"]) == 0
    rows = run_rows(killed / "history.csv")
    assert rows == run_rows(reference / "history.csv")
    rollouts = [r["rollout"] for r in rows if r["phase"] != "demo"]
    assert rollouts == [str(i) for i in range(14)]


def test_render_command(tmp_path, capsys):
    run_experiment(tiny(tmp_path, "gplvm"), progress=False)
    out = tmp_path / "best.png"
    code = main(["render", str(tmp_path / "gplvm"), "--out", str(out)])
    err = capsys.readouterr().err
    if code == 2 and "rendering is unavailable" in err:
        pytest.skip(err)
    assert code == 0 and out.stat().st_size > 0
    assert main(["render", str(tmp_path / "gplvm"), "--out", str(tmp_path / "x.gif")]) == 2


def test_free_form_options():
    config = load_config("experiments/configs/custom_task.yaml", ["task.options.speed=2"])
    assert config["task"]["options"] == {"target": [0.5, 0.0, 0.0], "speed": 2}
    config = load_config("experiments/configs/custom_task.yaml", ["task.options={speed: 2}"])
    assert config["task"]["options"] == {"speed": 2}


def test_sweep_report(tmp_path):
    from toolkit.curves import report_sweep

    from torchlatent.cli.sweep import sweep_runs

    base = tiny(tmp_path, "mi-gplvm", **{"output.dir": tmp_path / "sweep", "output.plots": "false",
                                         "sweep.methods": "[mi-gplvm, reps]", "sweep.seeds": "[0, 1]",
                                         "sweep.reps_epsilons": "[0.5]"})
    runs = sweep_runs(base)
    assert [label for label, _ in runs] == ["mi-gplvm", "mi-gplvm", "reps-eps0.5", "reps-eps0.5"]
    summaries = [run_experiment(config, progress=False) for _, config in runs]
    table = report_sweep(tmp_path / "sweep").splitlines()
    assert [row.split("|")[1].strip() for row in table[2:]] == ["mi-gplvm", "reps-eps0.5"]
    reached = sum(s["rollouts_to_1cm"] is not None for s in summaries[:2])
    assert f"({reached}/2 runs got there)" in table[2]
    assert (tmp_path / "sweep" / "learning_curves.png").stat().st_size > 0
    assert (tmp_path / "sweep" / "results.md").read_text().strip() == "\n".join(table)


def test_sweep_variants_repeat_the_grid_each_in_its_folder(tmp_path):
    from torchlatent.cli.sweep import sweep_runs

    config = load_config(None, [f"output.dir={tmp_path}", "sweep.methods=[mi-gplvm, cmaes]", "sweep.seeds=[0, 1]",
                                "sweep.variants={near: {task.bowl: [0.56, 0.05, 0.02]},"
                                " slow: {method.mi_gplvm.kappa: 2.0, budget: 5}}"])
    runs = sweep_runs(config)
    assert [label for label, _ in runs] == ["near/mi-gplvm"] * 2 + ["near/cmaes"] * 2 + ["slow/mi-gplvm"] * 2 \
        + ["slow/cmaes"] * 2
    near, slow = runs[0][1], runs[-1][1]
    assert near["output"]["dir"] == str(tmp_path / "near" / "mi-gplvm" / "seed0")
    assert slow["output"]["dir"] == str(tmp_path / "slow" / "cmaes" / "seed1")
    assert near["task"]["bowl"] == [0.56, 0.05, 0.02] and near["budget"] == config["budget"]
    assert slow["method"]["mi_gplvm"]["kappa"] == 2.0 and slow["budget"] == 5
    assert slow["task"]["bowl"] == config["task"]["bowl"]
    assert not near["sweep"]["variants"] and config["sweep"]["variants"]


@pytest.mark.parametrize("variants, message", [
    ("{a: {task.bowl: [1, 2]}}", "'sweep.variants.a': config key 'task.bowl' must be"),
    ("{a: {method.nope: 1}}", "'sweep.variants.a': unknown config key 'method.nope'"),
    ("{a: {output.dir: x}}", "'output.dir' cannot differ between variants"),
    ("{a/b: {budget: 3}}", "a variant name must be a folder name"),
    ("{a: 3}", "'sweep.variants.a' must map dotted config keys to values"),
])
def test_bad_sweep_variants_are_refused_naming_the_variant(variants, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_config(None, [f"sweep.variants={variants}"])
