"""Tasks the learning loop can act in.

The task classes are imported on first use: the study commands, which need only
:mod:`torchlatent.tasks.base`, do not load MuJoCo, the kinematics or matplotlib.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "FeedingTask": "torchlatent.tasks.feeding",
    "GymnasiumTask": "torchlatent.tasks.gymnasium",  # needs gymnasium (the [gym] extra)
    "InteractiveTask": "torchlatent.tasks.interactive",
    "PointReachTask": "torchlatent.tasks.point_reach",
    "ViaPointTask": "torchlatent.tasks.via_point",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
