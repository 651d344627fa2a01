"""Sweeps on the local process pool and on Ray: progress, failures, resumption, the same rows."""

import signal
import sys

import pytest

from torchlatent.cli import main
from torchlatent.cli.config import ConfigError, load_config
from torchlatent.cli.sweep import SweepError, run_sweep
from torchlatent.study.records import read_history_csv

TINY = ["task.name=point-reach", "task.n_demos=10", "budget=2", "method.n_seed=2", "method.mi_gplvm.latent_dim=2",
        "output.plots=false", "sweep.seeds=[0, 1]", "sweep.workers=2"]


def sweep_config(out, *overrides):
    return load_config("experiments/configs/feeding.yaml", [*TINY, f"output.dir={out}", *overrides])


def rows(run_dir):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_history_csv(run_dir / "history.csv")]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """A local sweep of two runs whose second one fails (a file stands where its directory goes)."""
    out = tmp_path_factory.mktemp("local")
    (out / "mi-gplvm").mkdir()
    (out / "mi-gplvm" / "seed1").write_text("in the way")
    lines = []
    with pytest.raises(SweepError, match="1 of 2 runs failed \\(mi-gplvm seed 1\\)"):
        for line in run_sweep(sweep_config(out)):
            lines.append(line)
    return out, lines


def test_a_failed_run_is_reported_and_the_others_finish(local_sweep):
    out, lines = local_sweep
    assert sorted(line[:6] for line in lines) == ["[1/2] ", "[2/2] "]
    [failed] = [line for line in lines if "FAILED" in line]
    assert "mi-gplvm seed 1: FAILED: ConfigError:" in failed and "seed1" in failed
    assert (out / "mi-gplvm" / "seed0" / "summary.json").exists()


def test_a_sweep_run_again_skips_finished_runs_and_retries_failed_ones(local_sweep, capsys):
    out, _ = local_sweep
    (out / "mi-gplvm" / "seed1").unlink()
    handler = signal.getsignal(signal.SIGTERM)
    assert main(["sweep", "experiments/configs/feeding.yaml", *TINY, f"output.dir={out}"]) == 0
    assert signal.getsignal(signal.SIGTERM) is handler  # the sweep's own handler is gone again
    printed = capsys.readouterr().out
    assert "mi-gplvm seed 0: " in printed and "(finished before)" in printed
    assert "mi-gplvm seed 1: best" in printed and (out / "mi-gplvm" / "seed1" / "summary.json").exists()


def test_ray_backend_needs_ray(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match='pip install "torchlatent\\[ray\\]"'):
        list(run_sweep(sweep_config(tmp_path, "sweep.backend=ray")))
    with pytest.raises(ConfigError, match="'sweep.address' needs sweep.backend=ray"):
        sweep_config(tmp_path, "sweep.address=auto")
    with pytest.raises(ConfigError, match="'sweep.backend' must be one of"):
        sweep_config(tmp_path, "sweep.backend=dask")


def test_ray_sweep_on_a_local_cluster(local_sweep, tmp_path):
    pytest.importorskip("ray")
    out, _ = local_sweep
    (tmp_path / "mi-gplvm").mkdir()
    (tmp_path / "mi-gplvm" / "seed1").write_text("in the way")
    lines = []
    with pytest.raises(SweepError, match="1 of 2 runs failed"):
        for line in run_sweep(sweep_config(tmp_path, "sweep.backend=ray")):  # a local cluster of 2 CPUs
            lines.append(line)
    assert any("mi-gplvm seed 1: FAILED: ConfigError:" in line for line in lines)
    assert any("mi-gplvm seed 0: best" in line for line in lines)
    assert rows(tmp_path / "mi-gplvm" / "seed0") == rows(out / "mi-gplvm" / "seed0")


def test_a_terminated_sweep_ends_its_workers_and_resumes(tmp_path):
    """SIGTERM to the sweep process alone: no worker goes on writing; running it again finishes."""
    import json
    import os
    import subprocess
    import time

    overrides = [*TINY, "budget=30", f"output.dir={tmp_path}"]
    proc = subprocess.Popen([sys.executable, "-m", "torchlatent.cli", "sweep", "experiments/configs/feeding.yaml",
                             *overrides], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    journals = [tmp_path / "mi-gplvm" / f"seed{k}" / "rollouts.jsonl" for k in (0, 1)]
    deadline = time.time() + 180
    while time.time() < deadline and not all(j.exists() and len(j.read_text().splitlines()) >= 3 for j in journals):
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "run the sweep again to continue it" in err
    written = [j.read_bytes() for j in journals]
    time.sleep(3)
    assert [j.read_bytes() for j in journals] == written  # the workers ended with the sweep
    assert not any((j.parent / "summary.json").exists() for j in journals)
    assert main(["sweep", "experiments/configs/feeding.yaml", *overrides]) == 0
    for journal in journals:
        trials = [json.loads(line)["rollout"] for line in journal.read_text().splitlines()]
        assert trials == list(range(32)) and (journal.parent / "summary.json").exists()
