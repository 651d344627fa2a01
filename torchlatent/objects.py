"""Importing user code named as ``"module:attribute"`` in configs."""

from __future__ import annotations

import importlib


def import_object(spec: str, name: str = "target"):
    """The attribute ``attr`` of module ``module`` for ``spec = "module:attr"``.

    Raises:
        ValueError: naming ``name`` when the spec is malformed, the module cannot be imported or
            has no such attribute.
    """
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"{name} must look like 'module:attribute', got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"{name}: cannot import module {module_name!r} ({err})") from None
    obj = module
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"{name}: module {module_name!r} has no attribute {attribute!r}")
        obj = getattr(obj, part)
    return obj
