"""Running one experiment from a resolved config: task, demos, method, run directory, outputs."""

from __future__ import annotations

import contextlib
import hashlib
import json
import reprlib
from pathlib import Path

import numpy as np
import torch
import yaml

from torchlatent.cli.config import DEFAULTS, ConfigError, load_config, with_defaults
from torchlatent.methods import SeededSurrogateMethod, config_section, registry
from torchlatent.objects import import_object
from torchlatent.primitives.io import load_demonstrations
from torchlatent.study.checkpoint import save_checkpoint
from torchlatent.study.columns import describe_demos
from torchlatent.study.driver import optimize
from torchlatent.study.history import History
from torchlatent.study.records import is_finite_number, read_history_csv, summarise
from torchlatent.study.run_directory import RunDirectory, RunDirectoryError
from torchlatent.study.study import Study
from torchlatent.tasks import FeedingTask, PointReachTask, ViaPointTask
from torchlatent.tasks.base import context_of, context_scale_of, goals_of, metric_names, metrics_of, via_points_of


def make_task(config: dict):
    """The task of ``task.name``: feeding (on ``task.robot``) and point-reach use ``task.bowl`` as
    their target; via-point is :class:`ViaPointTask` of ``task.options`` against the
    ``task.n_demos`` demos of seed ``task.demo_seed``; a gymnasium task is
    :class:`torchlatent.tasks.GymnasiumTask` of ``task.env`` in ``task.mode``, with ``task.options``
    its keyword arguments and ``task.make`` those of ``gymnasium.make``; a custom task is
    ``task.target`` ("module:Class") built with ``task.options``; an external task has no task
    object (None): the user's code executes the trials."""
    task_cfg = config["task"]
    if task_cfg["name"] == "feeding":
        return FeedingTask(bowl=task_cfg["bowl"], seed=task_cfg["demo_seed"], space=task_cfg["space"],
                           robot=task_cfg["robot"], ee=task_cfg["ee"] or None, keep_level=task_cfg["keep_level"])
    if task_cfg["name"] == "point-reach":
        return PointReachTask(target=task_cfg["bowl"], seed=task_cfg["demo_seed"])
    if task_cfg["name"] == "via-point":
        try:
            return ViaPointTask(**task_cfg["options"], n_demos=task_cfg["n_demos"], demo_seed=task_cfg["demo_seed"])
        except (TypeError, ValueError) as err:
            raise ConfigError(f"config key 'task.options' does not fit ViaPointTask: {err}") from None
    if task_cfg["name"] == "external":
        return None
    if task_cfg["name"] == "gymnasium":
        return _gymnasium_task(task_cfg)
    cls = import_object(task_cfg["target"], "config key 'task.target'")
    try:
        return cls(**task_cfg["options"])
    except TypeError as err:
        raise ConfigError(f"config key 'task.options' does not fit {task_cfg['target']}: {err}") from None


def _gymnasium_task(task_cfg: dict):
    from torchlatent.tasks import GymnasiumTask

    clash = sorted(set(task_cfg["options"]) & (set(task_cfg["make"]) | {"env", "mode"}))
    if clash:
        raise ConfigError(f"config keys 'task.options' and 'task.make' (or task.env / task.mode) both set {clash}")
    try:
        return GymnasiumTask(task_cfg["env"], mode=task_cfg["mode"], **task_cfg["options"], **task_cfg["make"])
    except ImportError as err:
        raise ConfigError(f"task.name 'gymnasium': {err}") from None
    except (TypeError, ValueError) as err:
        raise ConfigError(f"config keys 'task.env' / 'task.options' / 'task.make': {err}") from None


def load_demos(config: dict, task) -> torch.Tensor:
    """The ``task.n_demos`` first demonstrations of ``task.demos`` (0: all of them; 50 generated): (N, T, r)."""
    source, n = config["task"]["demos"], config["task"]["n_demos"]
    if source == "generate" or (source == "default" and not isinstance(task, FeedingTask)):
        return task.demonstrations(n=n or GENERATED_DEMOS, seed=config["task"]["demo_seed"])
    if source == "default":
        demos = task.load_demonstrations()
    else:
        try:
            demos = load_demonstrations(source)
        except ValueError as err:
            raise ConfigError(f"config key 'task.demos': {err}") from None
    return _first_demos(demos, n, source)


GENERATED_DEMOS = 50  # task.n_demos = 0 for generated demos


def _first_demos(demos: torch.Tensor, n: int, source) -> torch.Tensor:
    """The first ``n`` of ``demos`` (0: all)."""
    if demos.shape[0] < n:
        raise ConfigError(f"config key 'task.n_demos' = {n} but {source} holds only {demos.shape[0]} demos")
    return demos[: n or demos.shape[0]].to(torch.float64)


def method_options(config: dict) -> dict:
    """The options of ``method.name`` from its config subsection."""
    return dict(config["method"][config_section(config["method"]["name"])])


def check_against_demos(config: dict, demos: torch.Tensor) -> None:
    """Settings that only the demonstrations' size can check (before anything is written)."""
    m = config["method"]
    name, options = m["name"], method_options(config)
    n, r = demos.shape[0], demos.shape[-1]
    section = f"method.{config_section(name)}"
    if issubclass(registry()[name], SeededSurrogateMethod) and m["n_seed"] > n:
        raise ConfigError(f"config key 'method.n_seed' = {m['n_seed']} exceeds the {n} demonstrations")
    if issubclass(registry()[name], SeededSurrogateMethod) and m["n_seed"] < 2:
        raise ConfigError(f"config key 'method.n_seed' must be >= 2 for {name}, got {m['n_seed']}")
    if "latent_dim" in options:
        q, d = options["latent_dim"], r * m["n_basis"]
        if q > d:
            raise ConfigError(f"config key '{section}.latent_dim' = {q} exceeds the {d} ProMP weights "
                              f"({r} DoF x {m['n_basis']} basis functions)")
        if n < q + 2:
            raise ConfigError(f"config key '{section}.latent_dim' = {q} needs at least {q + 2} demos, got {n}")


# ---------------------------------------------------------------------- the run directory
def prepare_run(config: dict, resume: bool, overwrite: bool) -> RunDirectory:
    """Check ``output.dir`` against --resume / --overwrite; create it unless resuming.

    Raises:
        ConfigError: --resume and --overwrite together; --resume with no run there; a run there
            without either; a directory of other files; a file in the way; a resumed run whose
            config differs (output.dir aside).
    """
    if resume and overwrite:
        raise ConfigError("--resume and --overwrite exclude each other")
    run = RunDirectory(config["output"]["dir"])
    try:
        run.check_usable()
        if resume and not run.is_run:
            raise ConfigError(f"output.dir {run.path} holds no run to resume")
        if run.is_run:
            with run.lock():  # a run still going: "in use by pid N" comes first
                if resume:
                    _check_same_config(run, config)
                    return run
        run.create(overwrite=overwrite)
        with run.lock():
            run.write_atomic(run.config, dump_config_text(config).encode())
    except RunDirectoryError as err:
        raise ConfigError(str(err)) from None
    return run


def dump_config_text(config: dict) -> str:
    """The resolved config as YAML text (what config.yaml holds)."""
    return yaml.safe_dump(config, sort_keys=False)


def _check_same_config(run: RunDirectory, config: dict) -> None:
    if not run.config.is_file():
        raise ConfigError(f"{run.config} is missing: the run directory is damaged")
    try:
        saved = yaml.safe_load(run.config.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise ConfigError(f"{run.config} is not valid YAML ({err}): the run directory is damaged") from None
    if not isinstance(saved, dict) or not isinstance(saved.get("output"), dict):
        raise ConfigError(f"{run.config} is not a torchlatent config: the run directory is damaged")

    saved = with_defaults(saved, {k: v for k, v in config.items() if k not in DEFAULTS})  # older versions' files

    if isinstance(saved.get("budget"), int) and config["budget"] > saved["budget"]:
        saved = {**saved, "budget": config["budget"]}  # a larger budget: the run continues
    saved, config = _shaping(saved), _shaping(config)
    if dump_config_text(saved) != dump_config_text(config):  # serialised: linear even for aliased YAML
        keys = ", ".join(_differing_keys(saved, config)[:3])
        raise ConfigError(f"output.dir {run.path} holds a run with a different config ({keys}); cannot resume it")


def _shaping(config: dict) -> dict:
    """The config without what shapes no run: its output dir, the sweep's settings and the
    options of the registered methods other than the run's own."""
    method = config.get("method")
    if isinstance(method, dict):
        others = {config_section(name) for name in registry()} - {config_section(str(method.get("name", "")))}
        method = {k: v for k, v in method.items() if k not in others}
    return {**config, "output": {**config["output"], "dir": None}, "sweep": None, "method": method}


def _differing_keys(stored, now, prefix: str = "", depth: int = 3) -> list[str]:
    """The dotted keys whose values differ, as ``key: stored -> now``, down to ``depth`` levels."""
    if depth and isinstance(stored, dict) and isinstance(now, dict):
        differing = [k for k in sorted(set(stored) | set(now), key=str)
                     if dump_config_text(stored.get(k)) != dump_config_text(now.get(k))]
        return [key for k in differing
                for key in _differing_keys(stored.get(k), now.get(k), f"{prefix}{k}.", depth - 1)]
    return [f"{prefix.rstrip('.')}: {reprlib.repr(stored)} -> {reprlib.repr(now)}"]


def demo_rewards(run: RunDirectory, config: dict, task, demos: torch.Tensor) -> torch.Tensor:
    """Rewards of the demos, each computed (or asked for) once: every answer is appended to
    ``demo_rewards.jsonl`` as it comes, keyed to the demos and the task's settings, so an
    interrupted run resumes with the next demo; a file for other demos or settings is refused."""
    key = _demo_key(config, demos)
    entries = RunDirectory.read_jsonl(run.demo_rewards, repair=True)
    if entries and entries[0].get("key") != key:
        raise ConfigError(f"{run.demo_rewards} holds rewards of other demos or reward settings; "
                          "start afresh with --overwrite")
    if not entries:
        RunDirectory.append_jsonl(run.demo_rewards, {"key": key})
    rewards = [e["reward"] for e in entries[1:]]
    if any(not is_finite_number(r) for r in rewards):
        raise ConfigError(f"{run.demo_rewards} holds a reward that is not a finite number")
    for demo in demos[len(rewards):]:
        reward = task.reward(demo) if task is not None else None
        if not is_finite_number(reward):
            raise ConfigError(f"the reward of a demonstration must be a finite number, got {reward!r}")
        RunDirectory.append_jsonl(run.demo_rewards, {"reward": float(reward)})
        rewards.append(float(reward))
    return torch.tensor(rewards, dtype=torch.float64)


# task keys that came after 0.2: left out of the key at their defaults, so that 0.2's runs resume
LATER_TASK_KEYS = {"keep_level": 0.0, "env": "", "mode": "actions", "make": {}}


def _demo_key(config: dict, demos: torch.Tensor) -> str:
    task = {k: v for k, v in config["task"].items() if k not in ("on_failure", "n_demos")
            and not (k in LATER_TASK_KEYS and v == LATER_TASK_KEYS[k])}
    digest = hashlib.sha256(np.ascontiguousarray(demos.numpy()).tobytes())
    digest.update(yaml.safe_dump(task, sort_keys=True).encode())  # aliases stay anchors: linear in the file
    return digest.hexdigest()


def external_demo_rewards(config: dict, demos: torch.Tensor) -> torch.Tensor:
    """Rewards of an external task's demos: ``task.demo_rewards`` (.npy or a one-column CSV) or
    ``task.reward`` ("module:function" of a (T, r) trajectory)."""
    source = config["task"]["demo_rewards"]
    if config["task"]["reward"]:
        function = import_object(config["task"]["reward"], "config key 'task.reward'")
        values = [function(d) for d in demos]
    else:
        path = Path(source)
        try:
            values = (np.load(path, allow_pickle=False) if path.suffix == ".npy"
                      else np.loadtxt(path, delimiter=",", ndmin=1, encoding="utf-8-sig"))
        except (OSError, ValueError) as err:
            raise ConfigError(f"config key 'task.demo_rewards': cannot read {path} ({err})") from None
        values = np.asarray(values, dtype=float).reshape(-1).tolist()
    if len(values) < demos.shape[0]:
        raise ConfigError(f"config key 'task.demo_rewards': {len(values)} rewards for {demos.shape[0]} demos")
    values = values[: demos.shape[0]]
    if not all(is_finite_number(v) for v in values):
        raise ConfigError("the demonstrations' rewards must be finite numbers")
    return torch.tensor(values, dtype=torch.float64)


# ---------------------------------------------------------------------- commands
def run_experiment(config: dict, resume: bool = False, overwrite: bool = False, progress: bool = True) -> dict:
    """Run the experiment of a resolved config (see :func:`load_config`); returns the summary.

    Nothing is written before the config has been checked against the demonstrations. The run
    directory then holds config.yaml, demo_rewards.jsonl, the study's files (rollouts.jsonl and
    history.csv appended after every rollout), summary.json, history.json, model.pt and plots.
    With ``resume`` the run continues from its last finished trial.
    """
    if config["task"]["name"] == "external":
        raise ConfigError("task.name 'external' is executed by your own code: use torchlatent study / ask / tell")
    task = make_task(config)
    demos = load_demos(config, task)
    check_against_demos(config, demos)
    run = prepare_run(config, resume, overwrite)
    m = config["method"]
    try:
        with run.lock():
            rewards = demo_rewards(run, config, task, demos)
            if hasattr(task, "attach_run"):
                finished = len(RunDirectory.read_jsonl(run.rollouts)) if run.has_study else 0
                task.attach_run(run.path, run.run_id, finished)
            _extend_budget(run, m["n_seed"] + config["budget"])
            history = optimize(task, demos, m["name"], config["budget"], m["n_seed"], config["seed"], directory=run,
                               n_basis=m["n_basis"], on_failure=config["task"]["on_failure"], progress=progress,
                               demo_rewards=rewards, batch_size=m["batch_size"], workers=config["task"]["workers"],
                               warm_start=config["warm_start"], via_point_hint=config["via_point_hint"],
                               direction=config["direction"], **method_options(config))
            return write_outputs(run, config, history, task, demos)
    except RunDirectoryError as err:
        raise ConfigError(str(err)) from None


def _extend_budget(run: RunDirectory, total: int) -> None:
    """A resumed run with a larger budget: the study's budget raised to ``total`` trials, and
    config.yaml rewritten with the new budget."""
    if not run.has_study:
        return
    budget = RunDirectory.read_json(run.study)["budget"]
    if budget is not None and total > budget:
        Study.load(run).extend(total - budget)
        config = yaml.safe_load(run.config.read_text())
        config["budget"] = total - config["method"]["n_seed"]
        run.write_atomic(run.config, dump_config_text(config).encode())


def write_outputs(run: RunDirectory, config: dict, history: History, task, demos) -> dict:
    """summary.json, history.json, model.pt (latent methods) and the figures of a finished run."""
    summary = summarise_run(run, config)
    run.write_atomic(run.summary, json.dumps(summary, indent=2).encode())
    history.save(run.history_json)
    if history.model is not None:
        save_checkpoint(run.model, history.model, history.surrogate)
    if config["output"]["plots"]:
        from torchlatent.cli.plots import plot_run

        plot_run(run.plots, history, task, demos)
    return summary


def summarise_run(run: RunDirectory, config: dict) -> dict:
    """The summary of a run from its history.csv and study (see :func:`torchlatent.study.records.summarise`)."""
    spec = RunDirectory.read_json(run.study)
    rows = read_history_csv(run.history_csv)
    demo = [r["reward"] for r in rows if r["phase"] == "demo"]
    trials = [{**r, "failed": bool(r["error"])} for r in rows if r["phase"] != "demo"]
    summary = summarise(trials, demo, {k: tuple(v) for k, v in spec["goals"].items()}, config["method"]["n_seed"],
                        config["method"]["name"], config["seed"], tuple(spec["metric_names"]),
                        direction=spec.get("direction", "maximize"))
    summary["wall_time_s"] = max((r["wall_time_s"] for r in trials), default=0.0)
    return summary


def create_study(config: dict) -> Study:
    """``torchlatent study``: a new study in ``output.dir`` whose trials the user's code executes.

    Everything that can be checked without the directory is checked first; if anything fails
    after the directory was begun (the demos' rewards, the method's fit, a full disk, Ctrl-C),
    what was written is removed again, so that no half-made run directory is left behind.

    Raises:
        ConfigError: ``output.dir`` already holds a run or a study, or holds other files; the
            demos, their rewards or the method's options do not fit.
    """
    task = make_task(config)
    demos = load_demos(config, task) if task is not None else _external_demos(config)
    check_against_demos(config, demos)
    external_rewards = external_demo_rewards(config, demos) if task is None else None
    run = RunDirectory(config["output"]["dir"])
    try:
        run.check_usable()
    except RunDirectoryError as err:
        raise ConfigError(str(err)) from None
    if run.is_run:
        raise ConfigError(_occupied(run))
    made = []  # the directory and the parents this call creates, deepest first
    folder = run.path
    while not folder.exists():
        made.append(folder)
        folder = folder.parent
    run_id = None
    try:
        run.create(overwrite=False)
        run_id = run.run_id
        with run.lock():
            run.write_atomic(run.config, dump_config_text(config).encode())
            return _new_study(run, config, task, demos, external_rewards)
    except BaseException:
        if run_id is not None:
            run.discard(run_id)
            for folder in made[1:]:
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only if empty
        raise


def _occupied(run: RunDirectory) -> str:
    """Why ``torchlatent study`` refuses the run directory ``run``, naming what it can do instead."""
    if run.has_study:
        return (f"output.dir {run.path} already holds a study or run: choose another output.dir for a new "
                f"study (continue that one with torchlatent ask {run.path}, or raise its budget with "
                f"torchlatent study {run.path} --budget N)")
    return (f"output.dir {run.path} is a run directory without a study (a run that stopped before its first "
            "trial): choose another output.dir, or delete that directory")


def _new_study(run: RunDirectory, config: dict, task, demos: torch.Tensor, external_rewards) -> Study:
    m = config["method"]
    if task is None:
        rewards, metrics, names, goals = external_rewards, None, (), {}
    else:
        rewards = demo_rewards(run, config, task, demos)
        metrics = [metrics_of(task, d, float(r)) for d, r in zip(demos, rewards)]
        names, goals = metric_names(task), goals_of(task)
    context = context_of(task)
    scale = None if context is None else context_scale_of(task, context)
    via = via_points_of(task, demos) if config["via_point_hint"] else None
    try:
        study = Study.create(run, demos, rewards, method=m["name"], n_seed=m["n_seed"], seed=config["seed"],
                             n_basis=m["n_basis"], search_budget=config["budget"], metric_names=names,
                             goals=goals, demo_metrics=metrics, context=context, context_scale=scale,
                             warm_start=config["warm_start"], via_points=via, direction=config["direction"],
                             **method_options(config))
    except ValueError as err:
        raise ConfigError(str(err)) from None
    columns = describe_demos(config["task"]["demos"]) if task is None or config["task"]["demos"] not in \
        ("default", "generate") else None
    if columns is not None and len(columns["names"]) == demos.shape[-1]:
        study.spec = {**study.spec, "columns": columns}  # the user's names and duration for ask / tell
        run.write_atomic(run.study, json.dumps(study.spec, indent=1).encode())
    return study


def _external_demos(config: dict) -> torch.Tensor:
    try:
        demos = load_demonstrations(config["task"]["demos"])
    except ValueError as err:
        raise ConfigError(f"config key 'task.demos': {err}") from None
    return _first_demos(demos, config["task"]["n_demos"], config["task"]["demos"])


def open_run(run_dir) -> tuple[RunDirectory, dict]:
    """A finished or running run directory and its config, read only."""
    run = RunDirectory(run_dir)
    if not run.config.is_file():
        raise ValueError(f"run_dir {run.path} holds no run (config.yaml is missing)")
    return run, load_config(run.config)


def replot(run_dir) -> list[Path]:
    """Redraw the figures of a finished run from its history.json and config.yaml."""
    from torchlatent.cli.plots import plot_run
    from torchlatent.study.checkpoint import load_checkpoint

    run, config = open_run(run_dir)
    if not run.history_json.is_file():
        raise ValueError(f"run_dir {run.path} holds no finished run (history.json is missing)")
    task = make_task(config)
    history = History.load(run.history_json)
    if run.model.is_file():
        history.model, history.surrogate = load_checkpoint(run.model)
    return plot_run(run.plots, history, task, load_demos(config, task))


def render_best(run_dir, out) -> Path:
    """Picture (.png) or video (.mp4) of the best rollout of a finished feeding run."""
    from torchlatent.sim.render import render_scene, render_video

    run, config = open_run(run_dir)
    out = Path(out)
    if not run.history_json.is_file():
        raise ValueError(f"run_dir {run.path} holds no finished run (history.json is missing)")
    task = make_task(config)
    if not isinstance(task, FeedingTask):
        raise ValueError(f"run_dir {run.path}: only feeding runs can be rendered, not {config['task']['name']!r}")
    best = History.load(run.history_json).best()
    q_path = task.joint_path(best.executed)
    ee_path = [task.ee_path(best.executed).numpy()]
    if out.suffix == ".mp4":
        return render_video(task.model, q_path.numpy(), out, duration=task.duration, paths=ee_path)
    if out.suffix == ".png":
        return render_scene(task.model, out, q=q_path[q_path.shape[0] // 2].numpy(), paths=ee_path)
    raise ValueError(f"out must end in .png or .mp4, got {out.name}")


def suggest_next(run_dir) -> torch.Tensor | None:
    """The trajectory the run or study in ``run_dir`` would execute next, computing it without
    writing anything (None when it has used its whole budget). A study created from Python
    (``Study.create`` with a directory, no config.yaml) works as well."""
    run = RunDirectory(run_dir)
    if not run.has_study:
        what = "a study yet (it stopped before its first trial)" if run.config.is_file() else \
            "no run or study (study.json is missing)"
        raise ValueError(f"run_dir {run.path} holds {what}")
    trial = Study.load(run, read_only=True).peek()
    return None if trial is None else trial.trajectory
