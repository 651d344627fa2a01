"""One file holding a fitted latent model (ProMP + MI + GPLVM) and its reward surrogate.

A checkpoint holds only dicts, lists, tuples, strings, numbers, None and tensors, and is read with
``torch.load(weights_only=True)``: opening one runs no code from the file, so a ``model.pt`` from
someone else is safe to load (a file holding anything else is refused).
"""

from __future__ import annotations

import pickle
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch

from torchlatent._checks import is_scalar, plain_scalar
from torchlatent.bo.optimizer import BayesianOptimizer
from torchlatent.models.gplvm import MIGPLVM
from torchlatent.models.latent_model import LatentModel
from torchlatent.primitives.promp import ProMP

FORMAT = "torchlatent-checkpoint-2"


def _plain(value, where: str):
    """``value`` with numpy scalars/arrays and subclasses of builtins turned into plain types."""
    if value is None or type(value) in (bool, int, float, str) or isinstance(value, (torch.Tensor, torch.Size)):
        return value
    scalar = plain_scalar(value)
    if is_scalar(scalar):
        return scalar
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return torch.from_numpy(value.copy())
    if isinstance(value, OrderedDict):  # a state_dict: keep its type and _metadata
        plain = OrderedDict((k, _plain(v, f"{where}.{k}")) for k, v in value.items())
        if hasattr(value, "_metadata"):
            plain._metadata = value._metadata
        return plain
    if isinstance(value, dict):
        return {_plain(k, f"{where} key"): _plain(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        items = [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
        return items if isinstance(value, list) else tuple(items)
    raise ValueError(f"checkpoint entry {where} has type {type(value).__name__}; a checkpoint stores only "
                     "dicts, lists, strings, numbers, None and tensors")


def save_checkpoint(path, model: LatentModel, surrogate: BayesianOptimizer | None = None) -> None:
    """Write ``model`` (and the surrogate's settings and observations) to ``path``."""
    torch.save(_plain({
        "format": FORMAT,
        "promp": model.promp.state_dict(),
        "gplvm": model.gplvm.state_dict(),
        "weights": model.weights,
        "n_steps": model.n_steps,
        "surrogate": None if surrogate is None else surrogate.state_dict(),
    }, "checkpoint"), Path(path))


def load_checkpoint(path) -> tuple[LatentModel, BayesianOptimizer | None]:
    """Read a checkpoint written by :func:`save_checkpoint`; no code in the file is run.

    Raises:
        ValueError: naming ``path`` if it is missing, unreadable, not a checkpoint, or holds
            objects other than dicts, lists, strings, numbers and tensors (it is then not loaded).

    Example:
        >>> model, bo = load_checkpoint("runs/feeding/model.pt")
        >>> weights, paths = model.decode(bo.suggest())     # the next trajectory (1, T, r)
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path {path} does not exist")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as err:
        detail = next((line.strip() for line in str(err).splitlines() if "GLOBAL" in line), "")
        raise ValueError(f"path {path} is not a torchlatent checkpoint: it holds objects other than tensors, "
                         "numbers, strings, lists and dicts, and was refused without running them"
                         + (f" ({detail})" if detail else "")) from None
    except Exception as err:  # a truncated or foreign file: torch raises many kinds
        raise ValueError(f"path {path} is not a torchlatent checkpoint (cannot be read: "
                         f"{type(err).__name__}: {err})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise ValueError(f"path {path} is not a torchlatent checkpoint")
    try:
        model = LatentModel(ProMP.from_state_dict(state["promp"]), MIGPLVM.from_state_dict(state["gplvm"]),
                            state["weights"], state["n_steps"])
        surrogate = None if state["surrogate"] is None else BayesianOptimizer.from_state_dict(state["surrogate"])
    except KeyError as err:
        raise ValueError(f"path {path} is an incomplete torchlatent checkpoint (no entry {err})") from None
    return model, surrogate
