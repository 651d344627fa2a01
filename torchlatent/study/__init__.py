"""A run on disk or in memory: the Study (ask / tell / fail), its records, and the driver that loops it.

The names below are imported on first use: a command that only tells a reward does not load the
driver (tqdm, the rollout pool) or the checkpoint code (the latent models).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "load_checkpoint": "torchlatent.study.checkpoint",
    "save_checkpoint": "torchlatent.study.checkpoint",
    "optimize": "torchlatent.study.driver",
    "run_latent_bo": "torchlatent.study.driver",
    "History": "torchlatent.study.history",
    "RolloutRecord": "torchlatent.study.history",
    "RunDirectory": "torchlatent.study.run_directory",
    "RunDirectoryBusy": "torchlatent.study.run_directory",
    "RunDirectoryError": "torchlatent.study.run_directory",
    "InMemoryStorage": "torchlatent.study.storage",
    "RunDirectoryStorage": "torchlatent.study.storage",
    "Study": "torchlatent.study.study",
    "Trial": "torchlatent.study.study",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'torchlatent.study' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
