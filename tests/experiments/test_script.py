"""Experiment scripts end on bad input with one line naming the problem, not a traceback."""

import subprocess
import sys
from pathlib import Path

import pytest
from toolkit.script import config_arguments, run_script

from torchlatent.cli.config import ConfigError

EXPERIMENTS = Path(__file__).parents[2] / "experiments"


def test_a_config_error_is_one_line_on_stderr_and_status_2(capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["leaderboard.py"])

    def main():
        raise ConfigError("unknown config key 'sweep.worker'\n(did you mean 'workers'?)")

    with pytest.raises(SystemExit) as exit_:
        run_script(main)
    assert exit_.value.code == 2
    expected = "leaderboard.py: error: unknown config key 'sweep.worker' (did you mean 'workers'?)\n"
    assert capsys.readouterr().err == expected


def test_an_interrupt_is_status_130(capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["beyond.py"])

    def main():
        raise KeyboardInterrupt

    with pytest.raises(SystemExit) as exit_:
        run_script(main)
    assert exit_.value.code == 130 and capsys.readouterr().err == "beyond.py: interrupted\n"


def test_other_errors_are_not_hidden():
    def main():
        raise KeyError("a bug")

    with pytest.raises(KeyError):
        run_script(main)


def test_a_script_reports_bad_input_without_a_traceback(tmp_path):
    argv = [sys.executable, str(EXPERIMENTS / "leaderboard.py"), "run", "--problems", "E1", "sweep.worker=1"]
    done = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 2
    assert done.stderr == "leaderboard.py: error: unknown config key 'sweep.worker' (did you mean 'workers'?)\n"


def test_config_arguments_split_the_command_line_or_give_the_usage(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["contextual.py", "c.yaml", "budget=3", "--report-only"])
    assert config_arguments("[--report-only]") == ("c.yaml", ["budget=3", "--report-only"])
    monkeypatch.setattr(sys, "argv", ["contextual.py"])
    with pytest.raises(SystemExit) as exit_:
        config_arguments("[--report-only]")
    assert exit_.value.code == "usage: contextual.py CONFIG [key=value ...] [--report-only]"
