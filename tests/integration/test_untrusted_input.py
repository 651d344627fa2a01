"""What a run keeps of untrusted input: checkpoints and rollout info."""

import json
import os
import pickle
import warnings

import numpy as np
import pytest
import torch

from torchlatent import BayesianOptimizer, fit_latent_model, load_checkpoint, optimize, save_checkpoint
from torchlatent.tasks import PointReachTask
from torchlatent.tasks.base import Rollout, jsonable_info


# ------------------------------------------------------------------ checkpoints
@pytest.fixture(scope="module")
def fitted():
    task = PointReachTask()
    demos = task.demonstrations(10, n_steps=30)
    rewards = torch.tensor([task.reward(d) for d in demos], dtype=torch.float64)
    model = fit_latent_model(demos, rewards, latent_dim=2)
    bo = BayesianOptimizer(model.gplvm, kappa=2.0, seed=3)
    bo.observe(model.gplvm.latent[:4], rewards[:4])
    return model, bo


def _tensors(state, prefix=""):
    if isinstance(state, dict):
        for k, v in state.items():
            yield from _tensors(v, f"{prefix}.{k}")
    elif torch.is_tensor(state):
        yield prefix, state


def test_checkpoint_round_trips_bit_identically(tmp_path, fitted):
    model, bo = fitted
    save_checkpoint(tmp_path / "model.pt", model, bo)
    loaded, loaded_bo = load_checkpoint(tmp_path / "model.pt")
    def parts(model, bo):
        return dict(_tensors({"p": model.promp.state_dict(), "g": model.gplvm.state_dict(), "b": bo.state_dict()}))

    before, after = parts(model, bo), parts(loaded, loaded_bo)
    assert before.keys() == after.keys()
    for key in before:
        assert before[key].dtype == after[key].dtype and torch.equal(before[key], after[key]), key
    X = model.gplvm.latent
    assert all(torch.equal(a, b) for a, b in zip(model.decode(X), loaded.decode(X)))
    assert torch.equal(BayesianOptimizer.from_state_dict(bo.state_dict()).suggest(), loaded_bo.suggest())
    assert torch.load(tmp_path / "model.pt", weights_only=True)["format"] == "torchlatent-checkpoint-2"


def test_checkpoint_stores_numpy_settings_as_plain_numbers(tmp_path, fitted):
    model, bo = fitted
    saved = model.gplvm.transform.mi_options
    try:
        model.gplvm.transform.mi_options = {"n_bins": np.int64(8), "scale": np.float32(0.5), "edges": np.arange(3.0)}
        save_checkpoint(tmp_path / "model.pt", model, bo)
        loaded, _ = load_checkpoint(tmp_path / "model.pt")
        options = loaded.gplvm.transform.mi_options
        assert type(options["n_bins"]) is int and type(options["scale"]) is float
        assert torch.equal(options["edges"], torch.arange(3.0, dtype=torch.float64))
        model.gplvm.transform.mi_options = {"callback": print}
        with pytest.raises(ValueError, match=r"mi_options\.callback has type builtin_function_or_method"):
            save_checkpoint(tmp_path / "other.pt", model, bo)
    finally:
        model.gplvm.transform.mi_options = saved


class _System:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _Open:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


@pytest.mark.parametrize("payload", [_System, _Open])
@pytest.mark.parametrize("writer", ["torch", "torch-legacy", "pickle"])
def test_a_malicious_checkpoint_is_refused_without_running_it(tmp_path, payload, writer):
    marker = tmp_path / "marker"
    path = tmp_path / "model.pt"
    evil = {"format": "torchlatent-checkpoint-2", "promp": payload(marker)}
    if writer == "pickle":
        path.write_bytes(pickle.dumps(evil))
    else:
        torch.save(evil, path, _use_new_zipfile_serialization=writer == "torch")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch notes the pickle protocol of the plain pickle
        with pytest.raises(ValueError, match=f"path {path} is not a torchlatent checkpoint.*refused"):
            load_checkpoint(path)
    assert not marker.exists()


def test_unreadable_or_incomplete_checkpoints_name_the_file(tmp_path):
    (tmp_path / "text.pt").write_text("hello")
    torch.save({"format": "torchlatent-checkpoint-2"}, tmp_path / "partial.pt")
    with pytest.raises(ValueError, match="text.pt is not a torchlatent checkpoint"):
        load_checkpoint(tmp_path / "text.pt")
    with pytest.raises(ValueError, match="partial.pt is an incomplete torchlatent checkpoint"):
        load_checkpoint(tmp_path / "partial.pt")


# ------------------------------------------------------------------ rollout info
def test_rollout_info_holds_json_values_only():
    info = {"distance_m": np.float32(0.25), "steps": np.int64(7), "ok": np.bool_(True),
            "pose": np.array([[1.0, 2.0], [3.0, 4.0]]), "err": torch.tensor(0.5, dtype=torch.float64),
            "joints": torch.arange(3), "nested": [np.float64(1.5), {"k": (np.int32(2), None, "s")}], "name": "x"}
    rollout = Rollout(torch.zeros(2, 1), -1.0, info)
    assert rollout.info == {"distance_m": 0.25, "steps": 7, "ok": True, "pose": [[1.0, 2.0], [3.0, 4.0]],
                            "err": 0.5, "joints": [0, 1, 2], "nested": [1.5, {"k": [2, None, "s"]}], "name": "x"}
    assert type(rollout.info["distance_m"]) is float and type(rollout.info["steps"]) is int
    assert type(rollout.info["ok"]) is bool and type(rollout.info["err"]) is float
    assert json.loads(json.dumps(rollout.info)) == rollout.info
    assert jsonable_info({"a": np.float32(1.0)}) == {"a": 1.0}
    assert Rollout(torch.zeros(2, 1), -1.0).info == {}


@pytest.mark.parametrize(
    "info, match",
    [({"handle": object()}, r"Rollout.info\['handle'\] has type object"),
     ({"deep": {"inner": [1, object()]}}, r"Rollout.info\['deep'\]\['inner'\]\[1\] has type object"),
     ({3: 1.0}, "Rollout.info key 3 has type int; keys must be strings"),
     ({"z": 1j}, r"Rollout.info\['z'\] has type complex"),
     ({"objs": np.array([object()])}, r"Rollout.info\['objs'\] is a numpy array of dtype object"),
     ([("a", 1)], "Rollout.info must be a dict")],
)
def test_rollout_info_of_another_type_is_refused_naming_the_key(info, match):
    with pytest.raises(ValueError, match=match):
        Rollout(torch.zeros(2, 1), -1.0, info)


class _NumpyInfoTask(PointReachTask):
    def rollout(self, trajectory):
        rollout = super().rollout(trajectory)
        return Rollout(rollout.executed, rollout.reward, {"distance_m": np.float32(rollout.info["distance_m"]),
                                                          "tip": np.zeros(3)})


def test_numpy_info_from_a_task_reaches_the_run_files(tmp_path):
    from torchlatent.cli.config import load_config
    from torchlatent.cli.runner import run_experiment

    config = load_config("experiments/configs/custom_task.yaml", [
        f"output.dir={tmp_path / 'run'}", "budget=2", "method.n_seed=3", "task.n_demos=10",
        "method.mi_gplvm.latent_dim=2",
        "output.plots=false", f"task.target={__name__}:_NumpyInfoTask", "task.options={}"])
    run_experiment(config, progress=False)
    entries = [json.loads(line) for line in (tmp_path / "run" / "rollouts.jsonl").read_text().splitlines()]
    assert len(entries) == 5 and all(e["info"]["tip"] == [0.0, 0.0, 0.0] for e in entries)
    assert not any(e["info"].get("failed") for e in entries)


class _NoInfoTask(PointReachTask):
    def rollout(self, trajectory):
        rollout = super().rollout(trajectory)
        return Rollout(rollout.executed, rollout.reward)


def test_a_rollout_without_info_is_not_a_failure():
    task = _NoInfoTask()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a failed rollout warns
        history = optimize(task, task.demonstrations(10, n_steps=30), "mi-gplvm", 2, n_seed=3, latent_dim=2,
                           progress=False)
    assert len(history.records) == 5 and not any(r.info.get("failed") for r in history.records)
