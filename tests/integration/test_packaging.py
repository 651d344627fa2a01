"""The package as a user installs it: a wheel that carries its assets, and commands that write
only where they are told."""

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = {"wam": "wam.xml", "panda": "panda.xml"}


def _pip(*args, cwd=ROOT):
    subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", "--quiet", *args], cwd=cwd,
                   check=True)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    try:  # build with this environment's setuptools when it is new enough, else in pip's isolated one
        import setuptools

        isolation = ("--no-build-isolation",) if int(setuptools.__version__.split(".")[0]) >= 77 else ()
    except ImportError:
        isolation = ()
    _pip("wheel", "--no-deps", *isolation, "-w", str(out), str(ROOT))
    return next(out.glob("torchlatent-*.whl"))


def test_wheel_ships_the_assets_and_the_licences(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for robot, robot_file in ROBOTS.items():
        for name in (robot_file, "scene.xml", "README.md", "LICENSE"):
            assert f"torchlatent/assets/{robot}/{name}" in names
    for name in ("demos_wam.npz", "demos_panda.npz", "objects.xml"):
        assert f"torchlatent/assets/feeding/{name}" in names
    assert "torchlatent/assets/panda/assets/visual/link1.stl" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert any(n.endswith(".dist-info/licenses/assets/panda/LICENSE") for n in names)


def test_installed_wheel_runs_the_feeding_task_outside_the_checkout(wheel, tmp_path):
    target = tmp_path / "site"
    _pip("install", "--no-deps", "--target", str(target), str(wheel))
    script = ("import torchlatent; from torchlatent.tasks import FeedingTask; print(torchlatent.__file__)\n"
              "for task in (FeedingTask(), FeedingTask(robot='panda')):\n"
              "    print(task.rollout(task.load_demonstrations()[0]).info['distance_m'])")
    env = {**os.environ, "PYTHONPATH": str(target)}
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    module_file, *distances = result.stdout.split()
    assert module_file.startswith(str(target))
    assert len(distances) == 2 and all(0 < float(d) < 1 for d in distances)


def test_setuptools_packages_name_every_package_of_the_tree():
    from setuptools import find_namespace_packages

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {p for p in find_namespace_packages(str(ROOT), include=["torchlatent", "torchlatent.*"])}
    assert set(config["packages"]) == found | {"torchlatent.assets"}
    assert config["package-dir"] == {"torchlatent.assets": "assets"}


def test_asset_folders_are_menagerie_style():
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    for robot, robot_file in ROBOTS.items():
        folder = ROOT / "assets" / robot
        for name in (robot_file, "scene.xml", "README.md", "LICENSE"):
            assert (folder / name).is_file(), f"{folder / name} is missing"
        assert f'<include file="{robot_file}"/>' in (folder / "scene.xml").read_text()


def test_demos_command_writes_to_the_working_directory(tmp_path, monkeypatch):
    import torchlatent.tasks.feeding as feeding
    from torchlatent.cli import main

    written = []

    def fake_make_default_demos(path, n, seed, robot, ee):
        import torch

        assert (robot, ee) == ("wam", None)  # the defaults of --robot and --ee
        written.append(Path(path))
        return torch.zeros(n, 150, 3)

    monkeypatch.setattr(feeding, "make_default_demos", fake_make_default_demos)
    monkeypatch.chdir(tmp_path)
    assert main(["demos", "--n", "2"]) == 0
    assert len(written) == 1 and written[0].resolve().parent == tmp_path.resolve()
