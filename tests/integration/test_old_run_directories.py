"""A run directory written by version 0.2 (before the layout of the subpackages) still loads,
reports and resumes: ``data/run_v0_2`` is a feeding run of 3 seed + 2 search rollouts it wrote."""

import shutil
from pathlib import Path

import pytest

from torchlatent import History, Study, load_checkpoint
from torchlatent.cli import main

OLD = Path(__file__).parent / "data" / "run_v0_2"


@pytest.fixture
def old_run(tmp_path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(OLD, run)
    return run


def test_an_old_study_loads_with_its_trials(old_run):
    study = Study.load(old_run, read_only=True)
    assert study.n_finished == 5 and [t.phase for t in study.trials] == ["seed"] * 3 + ["search"] * 2
    assert study.best_trial.reward == max(t.reward for t in study.trials)


def test_an_old_history_and_checkpoint_load(old_run):
    history = History.load(old_run / "history.json")
    assert len(history.records) == 5 and history.records[-1].point.shape == (2,)
    model, surrogate = load_checkpoint(old_run / "model.pt")
    assert model.decode(history.records[-1].point[None])[0].shape == (1, 33)


def test_an_old_run_resumes_with_its_own_config_and_reports(old_run, capsys):
    config = old_run / "config.yaml"
    assert main(["run", str(config), f"output.dir={old_run}", "--resume", "--quiet"]) == 0
    assert main(["status", str(old_run)]) == 0
    assert "5" in capsys.readouterr().out
