"""The methods: one ask/tell protocol (:class:`Method`), and the registry that names them.

This module imports the built-in methods and sits above them; nothing below imports it. A user's
method joins in one of two ways, after which YAML (``method.name``), the CLI and
:func:`make_method` know it like a built-in:

    >>> @torchlatent.register                      # in the user's own module
    ... class MyMethod(torchlatent.Method):
    ...     name = "my-method"

or, for a package, an entry point in its ``pyproject.toml``, loaded on the first call of
:func:`registry`::

    [project.entry-points."torchlatent.methods"]
    my-method = "my_package.methods:MyMethod"
"""

from __future__ import annotations

import warnings
from importlib.metadata import entry_points

from torchlatent.methods.adaptive import AdaptiveMIGPLVM
from torchlatent.methods.base import Method, Proposal, SeededSurrogateMethod
from torchlatent.methods.bo_full import BOFull
from torchlatent.methods.cmaes import CMAES
from torchlatent.methods.hybrid import HybridMIGPLVM
from torchlatent.methods.latent import GPLVMUCB, MIGPLVMUCB
from torchlatent.methods.reps import REPS, reps_update
from torchlatent.methods.turbo import TuRBO
from torchlatent.methods.warm_start import WarmStart

ENTRY_POINT_GROUP = "torchlatent.methods"

_REGISTRY: dict[str, type[Method]] = {}
_plugins_loaded = False


def register(cls: type[Method]) -> type[Method]:
    """Class decorator: make the :class:`Method` subclass ``cls`` available under ``cls.name``."""
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise ValueError(f"register takes a subclass of torchlatent.Method, got {cls!r}")
    if not cls.name or cls.name in _REGISTRY:
        raise ValueError(f"method name {cls.name!r} is empty or taken")
    _REGISTRY[cls.name] = cls
    return cls


def _load_plugins() -> None:
    """Register the methods of the ``torchlatent.methods`` entry points (once); a plugin that
    fails to load is skipped with a warning naming it."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for point in entry_points(group=ENTRY_POINT_GROUP):
        if point.name in _REGISTRY:
            continue
        try:
            cls = point.load()
            if getattr(cls, "name", None) != point.name:
                raise ValueError(f"its class is named {getattr(cls, 'name', None)!r}")
            register(cls)
        except Exception as err:  # a broken plugin must not take the registry down
            warnings.warn(f"method plugin {point.name!r} ({point.value}) was not registered: {err}", stacklevel=2)


def registry() -> dict[str, type[Method]]:
    """Every registered method, by name: the built-ins (the paper's first), the user's, the plugins'."""
    _load_plugins()
    return dict(_REGISTRY)


def config_section(name: str) -> str:
    """The config subsection of a method's options: ``method.<section>`` (``bo-full`` -> ``bo_full``)."""
    return name.replace("-", "_")


def make_method(name: str, weights, rewards, seed: int = 0, n_seed: int = 10, **options) -> Method:
    """The registered method ``name`` built from the demonstrations' weights and rewards."""
    methods = registry()
    if name not in methods:
        raise ValueError(f"method must be one of {sorted(methods)}, got {name!r}")
    return methods[name](weights, rewards, seed=seed, n_seed=n_seed, **options)


def warm_start_methods() -> list[str]:
    """The names of the registered methods with ``supports_warm_start``, sorted."""
    return sorted(name for name, cls in registry().items() if getattr(cls, "supports_warm_start", False))


def warm_start_method(method: Method, earlier: WarmStart) -> None:
    """``method.warm_start(earlier)``, or ValueError naming a method that cannot use it."""
    if not getattr(method, "supports_warm_start", False):
        raise ValueError(f"method {method.name!r} cannot use warm_start or a via-point hint; methods that can: "
                         f"{', '.join(warm_start_methods())}")
    method.warm_start(earlier)


for _builtin in (MIGPLVMUCB, GPLVMUCB, AdaptiveMIGPLVM, HybridMIGPLVM, BOFull, CMAES, REPS, TuRBO):
    register(_builtin)

__all__ = ["AdaptiveMIGPLVM", "BOFull", "CMAES", "ENTRY_POINT_GROUP", "GPLVMUCB", "HybridMIGPLVM", "MIGPLVMUCB",
           "Method", "Proposal", "REPS", "SeededSurrogateMethod", "TuRBO", "WarmStart", "config_section", "make_method",
           "register", "registry", "reps_update", "warm_start_method", "warm_start_methods"]
