"""torchlatent: sample-efficient robot motion learning in a GPLVM latent space.

Data flow: demos (N, T, r) -> ProMP weights W (N, D) -> MI(W, R) (D,) -> MI-GPLVM latent X (N, Q)
-> UCB on the latent box -> decoded trajectory -> task rollout -> reward.

Layers, each importing only those before it: ``primitives`` -> ``relevance`` -> ``models`` ->
``bo`` -> ``methods`` -> ``study`` -> ``cli``; ``tasks`` and ``sim`` beside them, knowing no
method. The names below are imported on first use, so ``import torchlatent`` stays cheap.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "DemoSet": "torchlatent.primitives.demos",
    "ProMP": "torchlatent.primitives.promp",
    "mutual_information": "torchlatent.relevance.mi",
    "MIWeighting": "torchlatent.relevance.weighting",
    "GPLVM": "torchlatent.models.gplvm",
    "MIGPLVM": "torchlatent.models.gplvm",
    "LatentModel": "torchlatent.models.latent_model",
    "fit_latent_model": "torchlatent.models.latent_model",
    "BayesianOptimizer": "torchlatent.bo.optimizer",
    "Method": "torchlatent.methods",
    "Proposal": "torchlatent.methods",
    "make_method": "torchlatent.methods",
    "register": "torchlatent.methods",
    "registry": "torchlatent.methods",
    "History": "torchlatent.study.history",
    "RolloutRecord": "torchlatent.study.history",
    "Study": "torchlatent.study.study",
    "Trial": "torchlatent.study.study",
    "load_checkpoint": "torchlatent.study.checkpoint",
    "save_checkpoint": "torchlatent.study.checkpoint",
    "optimize": "torchlatent.study.driver",
    "run_latent_bo": "torchlatent.study.driver",
    "Rollout": "torchlatent.tasks.base",
    "StopRun": "torchlatent.tasks.base",
    "Task": "torchlatent.tasks.base",
}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("torchlatent")
    except PackageNotFoundError:  # a source checkout on sys.path, not installed
        return "0+unknown"


def __getattr__(name: str):
    if name == "__version__":  # read from the installed metadata on first use (importlib.metadata costs ~30 ms)
        globals()["__version__"] = value = _version()
        return value
    if name not in _EXPORTS:
        raise AttributeError(f"module 'torchlatent' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS, "__version__"})


__all__ = sorted(_EXPORTS)
