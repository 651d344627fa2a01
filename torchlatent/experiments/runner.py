"""Running one experiment from a resolved config: task, demos, method, files, plots."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from ..baselines import run_bo_full, run_cmaes, run_reps
from ..history import History
from ..loop import run_latent_bo
from ..replay import ReplayTask
from ..tasks import FeedingTask, PointReachTask
from .config import ConfigError, dump_config
from .records import RunRecords

RUN_FILES = ("config.yaml", "history.csv", "rollouts.jsonl", "summary.json", "history.json")


def make_task(config: dict):
    """The task named by ``task.name``, with the bowl (target) of ``task.bowl``."""
    task_cfg = config["task"]
    if task_cfg["name"] == "feeding":
        return FeedingTask(bowl=task_cfg["bowl"], seed=task_cfg["demo_seed"])
    return PointReachTask(target=task_cfg["bowl"], seed=task_cfg["demo_seed"])


def load_demos(config: dict, task) -> torch.Tensor:
    """The ``task.n_demos`` first demonstrations of ``task.demos``: (N, T, r)."""
    source, n = config["task"]["demos"], config["task"]["n_demos"]
    if source == "generate" or (source == "default" and not isinstance(task, FeedingTask)):
        return task.demonstrations(n, seed=config["task"]["demo_seed"])
    if source == "default":
        demos = task.load_demonstrations()
    else:
        path = Path(source)
        if not path.is_file():
            raise ConfigError(f"config key 'task.demos': file {path} does not exist")
        loaded = np.load(path)
        demos = torch.from_numpy(np.asarray(loaded["demos"] if isinstance(loaded, np.lib.npyio.NpzFile) else loaded))
    if demos.shape[0] < n:
        raise ConfigError(f"config key 'task.n_demos' = {n} but {source} holds only {demos.shape[0]} demos")
    return demos[:n].to(torch.float64)


def prepare_directory(config: dict, resume: bool, overwrite: bool) -> Path:
    """Create ``output.dir``; refuse to clobber a run unless resuming or overwriting."""
    out = Path(config["output"]["dir"])
    has_run = (out / "rollouts.jsonl").exists()
    if has_run and resume:
        saved = yaml.safe_load((out / "config.yaml").read_text())
        if saved != config:
            raise ConfigError(f"output.dir {out} holds a run with a different config; cannot resume it")
    elif has_run and not overwrite:
        raise ConfigError(f"output.dir {out} already holds a run: pass --resume to continue it or --overwrite")
    elif has_run:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(out / "plots", ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    dump_config(config, out / "config.yaml")
    return out


def run_method(config: dict, task, demos, callback, progress: bool) -> History:
    """Dispatch ``method.name``. Every method gets n_seed + budget executions in all."""
    m, seed, budget = config["method"], config["seed"], config["budget"]
    common = {"seed": seed, "n_basis": m["n_basis"], "callback": callback, "progress": progress}
    if m["name"] in ("mi-gplvm", "gplvm"):
        correction = None if m["mi_correction"] == "none" else m["mi_correction"]
        gplvm_options = {"mi_floor": m["mi_floor"],
                         "mi_options": {"estimator": m["mi_estimator"], "correction": correction}}
        return run_latent_bo(task, demos, budget, latent_dim=m["latent_dim"],
                             weighting="sqrt" if m["name"] == "mi-gplvm" else "none", n_seed=m["n_seed"],
                             kappa=m["kappa"], gplvm_options=gplvm_options, **common)
    if m["name"] == "reps":
        return run_reps(task, demos, m["n_seed"] + budget, epsilon=m["reps_epsilon"], batch=m["reps_batch"], **common)
    if m["name"] == "cmaes":
        return run_cmaes(task, demos, m["n_seed"] + budget, sigma=m["cmaes_sigma"], popsize=m["cmaes_popsize"], **common)
    return run_bo_full(task, demos, budget, n_seed=m["n_seed"], kappa=m["kappa"], **common)


def summarise(config: dict, history: History, wall_time: float) -> dict:
    """Best distance, executions needed to reach 1 cm and 3 mm, wall time."""
    distances = [r.info.get("distance_m", float("nan")) for r in history.records]
    n_seed_rows = sum(r.phase == "seed" for r in history.records)

    def first_below(threshold: float):
        return next((i + 1 for i, d in enumerate(distances) if d < threshold), None)

    after_30 = distances[: config["method"]["n_seed"] + 30]
    return {
        "method": config["method"]["name"],
        "seed": config["seed"],
        "n_rollouts": len(history.records),
        "n_seed_rollouts": n_seed_rows,
        "best_reward": max(r.reward for r in history.records),
        "best_distance_m": min(distances),
        "best_demo_distance_m": float((-history.demo_rewards.max()).sqrt()),
        "rollouts_to_1cm": first_below(0.01),
        "rollouts_to_3mm": first_below(0.003),
        "best_distance_after_30_search_m": min(after_30),
        "wall_time_s": wall_time,
    }


def run_experiment(config: dict, resume: bool = False, overwrite: bool = False, progress: bool = True) -> dict:
    """Run the experiment of a resolved config (see :func:`load_config`); returns the summary.

    Writes config.yaml, history.csv and rollouts.jsonl (both appended after every rollout),
    history.json, summary.json and plots/*.png to ``output.dir``. With ``resume`` the rollouts
    already in rollouts.jsonl are replayed instead of executed and the run continues.
    """
    start = time.perf_counter()
    out = prepare_directory(config, resume, overwrite)
    records = RunRecords(out, config["method"]["name"], config["seed"])
    entries = records.read()
    task = make_task(config)
    demos = load_demos(config, task)
    demo_rewards = torch.tensor([task.reward(d) for d in demos], dtype=torch.float64)
    records.start(demo_rewards, [task.distance(d) for d in demos], entries)
    replay = ReplayTask(task, records.as_replay(entries))

    def write(record, history) -> None:
        if record.rollout >= len(entries):
            records.append(record)

    history = run_method(config, replay, demos, write, progress)
    history.save(out / "history.json")
    summary = summarise(config, history, time.perf_counter() - start)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if config["output"]["plots"]:
        from .plots import plot_run

        plot_run(out, history, task, demos)
    return summary
