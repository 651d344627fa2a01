"""A method of the user's own, registered in their module or through an entry point, runs from YAML
and the CLI like a built-in (its options become config keys method.<name>.*)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import torchlatent.methods as methods
from torchlatent.cli import main
from torchlatent.cli.config import ConfigError, load_config

FEEDING = str(Path(__file__).parents[2] / "experiments" / "configs" / "feeding.yaml")
ROOT = str(Path(__file__).parents[2])

# A REPS with its own name and one extra option; it counts its tells in its state to prove it ran.
PLUGIN = """
import torchlatent
from torchlatent.methods import REPS
from torchlatent.methods.options import Option


class {cls}(REPS):
    name = "{name}"
    OPTIONS = {{**REPS.OPTIONS, "label": Option("mine", "a user's own option")}}
"""
TINY = ["budget=3", "task.n_demos=12", "method.n_seed=3", "output.plots=false", "--quiet"]


def test_a_method_registered_in_the_users_module_runs_from_yaml_and_the_cli(tmp_path, monkeypatch):
    monkeypatch.setattr(methods, "_REGISTRY", dict(methods._REGISTRY))  # my-reps stays in this test
    (tmp_path / "user_methods_a.py").write_text("import torchlatent\n" + PLUGIN.format(cls="MyReps", name="my-reps")
                                                + "\ntorchlatent.register(MyReps)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    config = load_config(FEEDING, ["plugins=[user_methods_a]", "method.name=my-reps", "method.my_reps.batch=3",
                                   "method.my_reps.label=lab"])
    assert config["method"]["my_reps"] == {"epsilon": 0.25, "batch": 3, "shrinkage": 0.5, "label": "lab"}
    with pytest.raises(ConfigError, match="method.my_reps.batch.*must be >= 2"):
        load_config(FEEDING, ["plugins=[user_methods_a]", "method.my_reps.batch=1"])
    out = tmp_path / "run"
    assert main(["run", FEEDING, "plugins=[user_methods_a]", "method.name=my-reps", "method.my_reps.batch=3",
                 f"output.dir={out}", *TINY]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "my-reps" and summary["n_rollouts"] == 6  # n_seed + budget


def test_an_unimportable_plugin_is_a_config_error_naming_it():
    with pytest.raises(ConfigError, match="plugins.*no_such_module_xyz"):
        load_config(FEEDING, ["plugins=[no_such_module_xyz]"])


def test_a_method_from_an_entry_point_runs_from_the_cli(tmp_path):
    (tmp_path / "ep_methods.py").write_text(PLUGIN.format(cls="EPReps", name="ep-reps"))
    dist = tmp_path / "ep_methods-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-methods\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[torchlatent.methods]\nep-reps = ep_methods:EPReps\n")
    out = tmp_path / "run"
    script = textwrap.dedent(f"""
        import sys
        from torchlatent.cli import main
        sys.exit(main(["run", {FEEDING!r}, "method.name=ep-reps", "method.ep_reps.batch=3",
                       "output.dir={out}", *{TINY!r}]))
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), ROOT])}
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "summary.json").read_text())["method"] == "ep-reps"
