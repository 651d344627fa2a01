"""Experiment configuration: YAML files, dotted overrides, validation against one schema.

Every key has a default and a type in :func:`schema`: ``DEFAULTS`` for the run, the task and the
sweep, and one section ``method.<name>`` per registered method, read from the method's own
option declarations (:class:`torchlatent.methods.options.Option`) when a config is loaded, so a
method registered after import is configurable like a built-in. A YAML file and then
``key=value`` overrides (values parsed as YAML: ``task.bowl=[0.55,0.1,0.02]``) are merged on top.
An unknown key or a value of the wrong type raises :class:`ConfigError` naming the key.
"""

from __future__ import annotations

import copy
import difflib
import importlib
import logging
import math
import re
from pathlib import Path

import yaml

from torchlatent.methods import config_section, registry, warm_start_methods

logger = logging.getLogger(__name__)

DEFAULTS: dict = {
    "plugins": [],  # modules imported before the config is checked: the methods they register become choices
    "seed": 0,
    "budget": 40,
    "direction": "maximize",  # maximize the task's reward | minimize it (a task that returns a cost)
    "task": {
        "name": "feeding",  # feeding | point-reach | via-point | gymnasium | custom | external (driven from outside)
        "bowl": [0.55, 0.05, 0.02],
        "space": "cartesian",  # feeding: cartesian (r = 3 ee positions) | joint (r = 7 joint angles)
        "robot": "wam",  # feeding: wam | panda | path/to/scene.xml (an MJCF feeding scene with your arm)
        "ee": "",  # feeding with a scene file: its ee site or body (default "ee")
        "keep_level": 0.0,  # feeding: largest tilt of the spoon from the vertical, rad (0: not constrained)
        "n_demos": 0,  # demos used, the first of the file; 0: all of the file (generated: 50)
        "demos": "default",  # default (shipped file) | generate | a .npy/.npz/.csv file or a CSV directory
        "demo_seed": 0,
        "target": "",  # custom: "module:Class" of the task
        "options": {},  # custom, via-point, gymnasium: keyword arguments of the task class (free-form)
        "env": "",  # gymnasium: the env id, e.g. Reacher-v5 (gymnasium-robotics ids too)
        "mode": "actions",  # gymnasium: actions (the ProMP is the action sequence) | targets (a tracked path)
        "make": {},  # gymnasium: keyword arguments of gymnasium.make (free-form)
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
        # + one subsection per registered method with its own options, e.g. method.reps.epsilon (schema())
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
}

FREE_FORM = ("task.options", "task.make", "sweep.variants")

CHOICES = {
    "direction": ("maximize", "minimize"),
    "task.name": ("feeding", "point-reach", "via-point", "gymnasium", "custom", "external"),
    "task.mode": ("actions", "targets"),
    "task.space": ("cartesian", "joint"),
    "task.on_failure": ("penalise", "stop"),
    "sweep.backend": ("local", "ray"),
}

# Sections that earlier versions kept for repository scripts; a run directory's config.yaml may
# still hold them, and they never changed a run: dropped on reading unless a script declares them.
RETIRED_SECTIONS = ("reprojection", "contextual")


def schema(sections: dict | None = None) -> dict:
    """Every key's default: ``DEFAULTS``, a ``method.<section>`` of option defaults per registered
    method, and the top-level ``sections`` a repository script declares for itself."""
    tree = copy.deepcopy(DEFAULTS)
    tree["method"].update({config_section(name): cls.defaults() for name, cls in registry().items()})
    tree.update(copy.deepcopy(sections or {}))
    return tree


def with_defaults(config: dict, sections: dict | None = None) -> dict:
    """A config as an older version wrote it, completed with today's defaults for the keys it
    lacks and without the retired sections (for comparing a stored config.yaml with a new one)."""
    def merge(default, value):
        if isinstance(default, dict) and isinstance(value, dict):
            return {**default, **{k: merge(default.get(k), v) for k, v in value.items()}}
        return value

    tree = schema(sections)
    config = {k: v for k, v in config.items() if k not in RETIRED_SECTIONS or k in tree}
    if isinstance(config.get("method"), dict):  # options added since take the values the run began with
        config["method"] = {**config["method"], **{
            config_section(name): cls.stored_options(config["method"][config_section(name)])
            for name, cls in registry().items() if isinstance(config["method"].get(config_section(name)), dict)}}
    return merge(tree, config)


class ConfigError(ValueError):
    """A config file, key or value is invalid; the message names it."""


class _Loader(yaml.SafeLoader):
    """YAML with the floats of YAML 1.2: ``1e-3`` is a number (YAML 1.1 reads it as a string)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                 |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
                 |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                 |[-+]?\.(?:inf|Inf|INF)
                 |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def parse_yaml(text: str):
    """``text`` parsed as YAML (safe; floats as in YAML 1.2)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader


def load_config(path=None, overrides: list[str] | tuple[str, ...] = (), sections: dict | None = None) -> dict:
    """The :func:`schema`'s defaults, updated by the YAML file at ``path`` and then by ``key=value``
    overrides; ``sections`` are top-level sections (name -> defaults) a repository script reads."""
    loaded = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"config file {path} does not exist")
        try:
            loaded = parse_yaml(path.read_text()) or {}
        except (yaml.YAMLError, UnicodeDecodeError) as err:
            raise ConfigError(f"config file {path} is not valid YAML: {err}") from None
        if not isinstance(loaded, dict):
            raise ConfigError(f"config file {path} must hold a mapping of keys")
    parsed = []
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {item!r} must look like key=value")
        try:
            parsed.append((key, parse_yaml(raw)))
        except yaml.YAMLError:
            raise ConfigError(f"override {key}: cannot parse value {raw!r}") from None
    plugins = dict(parsed).get("plugins", loaded.get("plugins", []))
    import_plugins(plugins)  # before the schema: their methods bring their own sections
    tree = schema(sections)
    config = copy.deepcopy(tree)
    loaded = {k: v for k, v in loaded.items() if k not in RETIRED_SECTIONS or k in tree}
    _merge(config, tree, loaded, prefix="")
    for key, value in parsed:
        set_key(config, key, value, tree)
    validate(config)
    return config


def warn_unselected_options(overrides, config: dict) -> None:
    """Log a warning for each ``key=value`` override of an option of a method other than
    ``method.name`` (``method.name=reps method.mi_gplvm.kappa=2``): one run would ignore it."""
    selected = config_section(config["method"]["name"])
    for item in overrides:
        parts = item.partition("=")[0].split(".")
        if len(parts) == 3 and parts[0] == "method" and parts[1] != selected:
            logger.warning("override %s is ignored: method.name is %r", item, config["method"]["name"])


def import_plugins(modules) -> None:
    """Import the ``plugins`` modules (importable names, e.g. a module next to the config)."""
    if not isinstance(modules, list) or not all(isinstance(m, str) and m for m in modules):
        raise ConfigError(f"config key 'plugins' must list module names, got {modules!r}")
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as err:
            raise ConfigError(f"config key 'plugins': cannot import {module!r}: {err}") from None


def set_key(config: dict, dotted: str, value, tree: dict | None = None) -> None:
    """Set ``config[a][b] = value`` for ``dotted = "a.b"``, checking the key and the type against
    ``tree`` (default: :func:`schema`)."""
    tree = schema() if tree is None else tree
    *sections, leaf = dotted.split(".")
    node, default, prefix = config, tree, ""
    if ".".join(sections) in FREE_FORM:
        get_key(config, ".".join(sections))[leaf] = value
        return
    for part in sections:
        if not isinstance(default.get(part), dict):
            raise ConfigError(f"unknown config key {dotted!r}{_did_you_mean(part, default)}")
        node, default, prefix = node[part], default[part], prefix + part + "."
    _assign(node, default, prefix, leaf, value)


def _merge(node: dict, default: dict, values: dict, prefix: str) -> None:
    for key, value in values.items():
        _assign(node, default, prefix, str(key), value)


def _did_you_mean(key: str, default: dict) -> str:
    close = difflib.get_close_matches(key, [str(k) for k in default], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _assign(node: dict, default: dict, prefix: str, key: str, value) -> None:
    """node[key] = value, where ``default`` is the schema of ``node`` and ``prefix`` its path; a
    method's option is checked by its own :class:`~torchlatent.methods.options.Option`."""
    if key not in default:
        raise ConfigError(f"unknown config key {prefix + key!r}{_did_you_mean(key, default)}")
    if isinstance(default[key], dict):
        if not isinstance(value, dict):
            raise ConfigError(f"config key {prefix + key!r} is a section; set its keys instead")
        if prefix + key in FREE_FORM:  # a whole mapping replaces; "task.options.k=v" sets one entry
            node[key] = dict(value)
        else:
            _merge(node[key], default[key], value, prefix + key + ".")
    elif prefix.startswith("method.") and prefix.count(".") == 2:
        cls = _method_of_section(prefix.split(".")[1])
        try:
            node[key] = cls.declared_options()[key].check(cls.name, key, value)
        except ValueError as err:
            raise ConfigError(f"config key {prefix + key!r}: {err}") from None
    else:
        node[key] = _coerce(prefix + key, value, default[key])


def _method_of_section(section: str):
    return {config_section(name): cls for name, cls in registry().items()}[section]


def _coerce(key: str, value, default):
    """Check ``value`` against the type of ``default``; ints are accepted for floats."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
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
        raise ConfigError(f"config key {key!r} must be {_A[type(default).__name__]}, got {value!r}")
    return value


_A = {"bool": "true or false", "int": "an integer", "float": "a number", "str": "a string", "list": "a list"}


def validate(config: dict) -> None:
    """Check choices and ranges that types alone do not catch."""
    methods = registry()
    if config["method"]["name"] not in methods:
        raise ConfigError(f"config key 'method.name' must be one of {list(methods)}, got {config['method']['name']!r}"
                          f"{_did_you_mean(str(config['method']['name']), methods)}")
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
    if config["task"]["name"] == "gymnasium" and not config["task"]["env"]:
        raise ConfigError("config key 'task.env' must name the Gymnasium env of task.name 'gymnasium', e.g. Reacher-v5")
    if config["task"]["name"] == "feeding":  # the feeding task's own keys: any other task ignores them
        _validate_feeding(config["task"])
    bowl = config["task"]["bowl"]
    if len(bowl) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in bowl):
        raise ConfigError(f"config key 'task.bowl' must be [x, y, z] in metres, got {bowl!r}")
    for key in ("budget", "task.workers", "method.n_basis", "method.n_seed", "method.batch_size"):
        if get_key(config, key) < 1:
            raise ConfigError(f"config key {key!r} must be >= 1, got {get_key(config, key)}")
    if config["task"]["n_demos"] < 0:
        raise ConfigError(f"config key 'task.n_demos' must be >= 0 (0: all), got {config['task']['n_demos']}")
    for name, cls in methods.items():  # options that do not go together (each was checked as it was set)
        section = config_section(name)
        try:
            cls.check_options(config["method"][section])
        except ValueError as err:
            raise ConfigError(f"config section 'method.{section}': {err}") from None
    if not all(isinstance(d, str) and d for d in config["warm_start"]):
        raise ConfigError(f"config key 'warm_start' must list run directories, got {config['warm_start']!r}")
    if (config["warm_start"] or config["via_point_hint"]) and \
            not getattr(methods[config["method"]["name"]], "supports_warm_start", False):
        raise ConfigError(f"config keys 'warm_start' / 'via_point_hint': method {config['method']['name']!r} "
                          f"cannot be warm-started; methods that can: {', '.join(warm_start_methods())}")
    sweep = config["sweep"]
    for method in sweep["methods"]:
        if method not in methods:
            raise ConfigError(f"config key 'sweep.methods' has unknown method {method!r}; choose from {list(methods)}")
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


def _validate_feeding(task: dict) -> None:
    robot = task["robot"]
    if robot not in ("wam", "panda") and not (robot.endswith(".xml") and Path(robot).is_file()):
        raise ConfigError(f"config key 'task.robot' must be wam, panda or an existing MJCF .xml file, got {robot!r}")
    if task["ee"] and robot in ("wam", "panda"):
        raise ConfigError(f"config key 'task.ee' names the ee of a scene file; the shipped {robot} has its own")
    if not 0 <= task["keep_level"] < math.pi:
        raise ConfigError(f"config key 'task.keep_level' must be a tilt bound in [0, pi) radians (0: off), "
                          f"got {task['keep_level']!r}")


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
