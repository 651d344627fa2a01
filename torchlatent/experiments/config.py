"""Experiment configuration: YAML files, dotted overrides, validation against a schema.

Every key has a default and a type in ``DEFAULTS``; a YAML file and then ``key=value``
overrides (values parsed as YAML: ``task.bowl=[0.55,0.1,0.02]``) are merged on top. An unknown
key or a value of the wrong type raises :class:`ConfigError` naming the key.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import yaml

from ..contextual import warm_start_methods
from ..method import config_section, registry

METHOD_CLASSES = registry()
METHODS = tuple(METHOD_CLASSES)

DEFAULTS: dict = {
    "seed": 0,
    "budget": 40,
    "task": {
        "name": "feeding",  # feeding | point-reach | via-point | custom | external (study driven from outside)
        "bowl": [0.55, 0.05, 0.02],
        "space": "cartesian",  # feeding: cartesian (r = 3 ee positions) | joint (r = 7 joint angles)
        "robot": "wam",  # feeding: wam | panda | path/to/scene.xml (an MJCF feeding scene with your arm)
        "ee": "",  # feeding with a scene file: its ee site or body (default "ee")
        "n_demos": 50,
        "demos": "default",  # default (shipped file) | generate | a .npy/.npz/.csv file or a CSV directory
        "demo_seed": 0,
        "target": "",  # custom: "module:Class" of the task
        "options": {},  # custom, via-point: keyword arguments of the task class (free-form)
        "demo_rewards": "",  # external: .npy or one-column CSV of the demos' rewards
        "reward": "",  # external: "module:function" computing a demo's reward instead
        "on_failure": "penalise",  # a rollout that raises: penalise (record and go on) | stop
        "workers": 1,  # processes executing a batch's rollouts, each with its own copy of the task
    },
    "method": {
        "name": "mi-gplvm",
        "n_basis": 11,
        "n_seed": 10,
        "batch_size": 1,  # trials asked and executed at once (q-batch UCB for the latent methods)
        # one subsection per registered method with its own options, e.g. method.reps.epsilon
        **{config_section(name): dict(cls.OPTIONS) for name, cls in METHOD_CLASSES.items()},
    },
    "warm_start": [],  # earlier run directories (other contexts) that warm-start this run
    "via_point_hint": False,  # first execute the ProMP conditioned on the task's via-points
    "output": {"dir": "runs/feeding", "plots": True},
    "sweep": {
        "methods": ["mi-gplvm"],
        "seeds": [0],
        "workers": 2,  # runs at once (local backend, or the CPUs of a local Ray cluster)
        "reps_epsilons": [0.25, 1.0],
        "backend": "local",  # local (process pool) | ray
        "address": "",  # ray: "" starts a local cluster; auto | ray://HOST:PORT joins one
        "variants": {},  # name -> {dotted key: value}: the grid is run once per variant, in output.dir/<name>
    },
    "reprojection": {"n_splits": 10, "train_fraction": 0.7},
    "contextual": {  # experiments/contextual.py: new bowl positions after earlier ones
        "earlier_bowls": [],  # learned first, from scratch, with n_seed + earlier_budget executions each
        "earlier_budget": 30,
        "new_bowl_seed": 0,  # new bowl k (for sweep.seeds[k]) drawn with this seed ...
        "new_bowl_distance": [0.02, 0.06],  # ... this far (m) from every earlier bowl
        "scratch_executions": 50,  # at most, per run from scratch ...
        "warm_executions": 20,  # ... and per warm-started run
        "stop_distance": 0.003,  # a run stops once this close (m)
        "new_bowl_methods": [],  # the methods learning the new bowls ([]: method.name)
        "variants": ["scratch", "warm", "warm+hint"],  # how each of them learns a new bowl
        "walking_bowls": [],  # the walking bowl: positions in order, each warm-started from all before
        "walking_seeds": [0],
        "walking_stop_distance": 0.01,  # a walking-bowl run stops once this close (m)
    },
}

FREE_FORM = ("task.options", "sweep.variants")

CHOICES = {
    "task.name": ("feeding", "point-reach", "via-point", "custom", "external"),
    "task.space": ("cartesian", "joint"),
    "task.on_failure": ("penalise", "stop"),
    "method.name": METHODS,
    "sweep.backend": ("local", "ray"),
    **{f"method.{config_section(name)}.{key}": tuple(values)
       for name, cls in METHOD_CLASSES.items() for key, values in cls.CHOICES.items()},
}


class ConfigError(ValueError):
    """A config file, key or value is invalid; the message names it."""


def load_config(path=None, overrides: list[str] | tuple[str, ...] = ()) -> dict:
    """DEFAULTS, updated by the YAML file at ``path`` and then by ``key=value`` overrides."""
    config = copy.deepcopy(DEFAULTS)
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"config file {path} does not exist")
        try:
            loaded = yaml.safe_load(path.read_text()) or {}
        except (yaml.YAMLError, UnicodeDecodeError) as err:
            raise ConfigError(f"config file {path} is not valid YAML: {err}") from None
        if not isinstance(loaded, dict):
            raise ConfigError(f"config file {path} must hold a mapping of keys")
        _merge(config, loaded, prefix="")
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {item!r} must look like key=value")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"override {key}: cannot parse value {raw!r}") from None
        set_key(config, key, value)
    validate(config)
    return config


def set_key(config: dict, dotted: str, value) -> None:
    """Set ``config[a][b] = value`` for ``dotted = "a.b"``, checking the key and the type."""
    *sections, leaf = dotted.split(".")
    node, default, prefix = config, DEFAULTS, ""
    if ".".join(sections) in FREE_FORM:
        get_key(config, ".".join(sections))[leaf] = value
        return
    for part in sections:
        if not isinstance(default.get(part), dict):
            raise ConfigError(f"unknown config key {dotted!r}")
        node, default, prefix = node[part], default[part], prefix + part + "."
    _assign(node, default, prefix, leaf, value)


def _merge(node: dict, values: dict, prefix: str) -> None:
    for key, value in values.items():
        _assign(node, _default_at(prefix), prefix, str(key), value)


def _assign(node: dict, default: dict, prefix: str, key: str, value) -> None:
    """node[key] = value, where ``default`` is the schema of ``node`` and ``prefix`` its path."""
    if key not in default:
        raise ConfigError(f"unknown config key {prefix + key!r}")
    if isinstance(default[key], dict):
        if not isinstance(value, dict):
            raise ConfigError(f"config key {prefix + key!r} is a section; set its keys instead")
        if prefix + key in FREE_FORM:  # a whole mapping replaces; "task.options.k=v" sets one entry
            node[key] = dict(value)
        else:
            _merge(node[key], value, prefix + key + ".")
    else:
        node[key] = _coerce(prefix + key, value, default[key])


def _default_at(prefix: str) -> dict:
    node = DEFAULTS
    for part in filter(None, prefix.split(".")):
        node = node[part]
    return node


def _coerce(key: str, value, default):
    """Check ``value`` against the type of ``default``; ints are accepted for floats."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                pass
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
        if ok and not math.isfinite(value):
            raise ConfigError(f"config key {key!r} must be a finite number, got {value!r}")
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, list):
        ok = isinstance(value, list)
    else:  # pragma: no cover - every default is one of the above
        ok = True
    if not ok:
        raise ConfigError(f"config key {key!r} must be a {type(default).__name__}, got {value!r}")
    return value


def validate(config: dict) -> None:
    """Check choices and ranges that types alone do not catch."""
    for key, choices in CHOICES.items():
        value = get_key(config, key)
        if value not in choices:
            raise ConfigError(f"config key {key!r} must be one of {list(choices)}, got {value!r}")
    if config["task"]["name"] == "external":
        if config["task"]["demos"] in ("default", "generate"):
            raise ConfigError("config key 'task.demos' must be a file or directory of demonstrations for an "
                              "external task")
        if bool(config["task"]["demo_rewards"]) == bool(config["task"]["reward"]):
            raise ConfigError("an external task needs exactly one of 'task.demo_rewards' (a file) and "
                              "'task.reward' (module:function)")
    if config["task"]["name"] == "custom":
        if ":" not in config["task"]["target"]:
            raise ConfigError("config key 'task.target' must name the custom task as 'module:Class'")
        if config["task"]["demos"] in ("default", "generate"):
            raise ConfigError("config key 'task.demos' must be a file or directory of demonstrations for a custom task")
    robot = config["task"]["robot"]
    if robot not in ("wam", "panda") and not (robot.endswith(".xml") and Path(robot).is_file()):
        raise ConfigError(f"config key 'task.robot' must be wam, panda or an existing MJCF .xml file, got {robot!r}")
    if config["task"]["ee"] and robot in ("wam", "panda"):
        raise ConfigError(f"config key 'task.ee' names the ee of a scene file; the shipped {robot} has its own")
    bowl = config["task"]["bowl"]
    if len(bowl) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in bowl):
        raise ConfigError(f"config key 'task.bowl' must be [x, y, z] in metres, got {bowl!r}")
    for key in ("budget", "task.n_demos", "task.workers", "method.n_basis", "method.n_seed", "method.batch_size"):
        if get_key(config, key) < 1:
            raise ConfigError(f"config key {key!r} must be >= 1, got {get_key(config, key)}")
    if not 0 < config["reprojection"]["train_fraction"] < 1:
        raise ConfigError("config key 'reprojection.train_fraction' must lie in (0, 1)")
    for name, cls in METHOD_CLASSES.items():
        section = config_section(name)
        try:
            cls.check_options(config["method"][section])
        except ValueError as err:
            raise ConfigError(f"config section 'method.{section}': {err}") from None
    if not all(isinstance(d, str) and d for d in config["warm_start"]):
        raise ConfigError(f"config key 'warm_start' must list run directories, got {config['warm_start']!r}")
    if (config["warm_start"] or config["via_point_hint"]) and \
            not getattr(METHOD_CLASSES[config["method"]["name"]], "supports_warm_start", False):
        raise ConfigError(f"config keys 'warm_start' / 'via_point_hint': method {config['method']['name']!r} "
                          f"cannot be warm-started; methods that can: {', '.join(warm_start_methods())}")
    sweep = config["sweep"]
    for method in sweep["methods"]:
        if method not in METHODS:
            raise ConfigError(f"config key 'sweep.methods' has unknown method {method!r}; choose from {list(METHODS)}")
    if not sweep["seeds"] or not all(isinstance(s, int) and not isinstance(s, bool) for s in sweep["seeds"]):
        raise ConfigError(f"config key 'sweep.seeds' must list integers, got {sweep['seeds']!r}")
    if not all(isinstance(e, (int, float)) and not isinstance(e, bool) and e > 0 for e in sweep["reps_epsilons"]):
        raise ConfigError(f"config key 'sweep.reps_epsilons' must hold positive numbers, got {sweep['reps_epsilons']}")
    if sweep["workers"] < 1:
        raise ConfigError(f"config key 'sweep.workers' must be >= 1, got {sweep['workers']}")
    if sweep["address"] and sweep["backend"] != "ray":
        raise ConfigError(f"config key 'sweep.address' needs sweep.backend=ray, got backend {sweep['backend']!r}")
    for name in sweep["variants"]:
        apply_variant(config, name)


VARIANT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def apply_variant(config: dict, name: str) -> dict:
    """A copy of ``config`` with the overrides of ``sweep.variants[name]`` (a mapping of dotted keys
    to values) applied and checked, and without variants of its own.

    Raises:
        ConfigError: naming the variant and the key, for an invalid name, key or value, or a
            ``sweep.*`` / ``output.*`` key (a variant is one cell of the grid, in its own folder).
    """
    where = f"config key 'sweep.variants.{name}'"
    if not isinstance(name, str) or not VARIANT_NAME.fullmatch(name):
        raise ConfigError(f"{where}: a variant name must be a folder name of letters, digits and _.+-")
    overrides = config["sweep"]["variants"][name]
    if not isinstance(overrides, dict):
        raise ConfigError(f"{where} must map dotted config keys to values, got {overrides!r}")
    variant = copy.deepcopy(config)
    variant["sweep"]["variants"] = {}
    for key, value in overrides.items():
        if str(key).split(".")[0] in ("sweep", "output"):
            raise ConfigError(f"{where}: {key!r} cannot differ between variants")
        try:
            set_key(variant, str(key), value)
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from None
    try:
        validate(variant)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None
    return variant


def get_key(config: dict, dotted: str):
    """``config[a][b]`` for ``dotted = "a.b"``."""
    node = config
    for part in dotted.split("."):
        node = node[part]
    return node


def dump_config(config: dict, path) -> None:
    """Write the resolved config as YAML."""
    Path(path).write_text(yaml.safe_dump(config, sort_keys=False))
