"""The interface between the learning loop and the world it acts in."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from torchlatent._checks import as_tensor, is_scalar, plain_scalar


@dataclass
class Rollout:
    """One execution of a trajectory.

    Attributes:
        executed: (T, r) trajectory the system actually followed.
        reward: scalar reward of the execution (higher is better).
        info: task-specific extras (e.g. ``{"distance_m": 0.012}``) as JSON values: numpy and
            torch values are converted on construction, other types are refused, None becomes
            ``{}`` (see :func:`jsonable_info`).
    """

    executed: torch.Tensor
    reward: float
    info: dict | None = None

    def __post_init__(self):
        self.info = {} if self.info is None else jsonable_info(self.info, "Rollout.info")


@runtime_checkable
class Task(Protocol):
    """What the loop needs of a task: rewards of recorded motions and new executions."""

    def reward(self, trajectory: torch.Tensor) -> float:
        """Reward of a recorded (T, r) trajectory, e.g. a demonstration."""
        ...

    def rollout(self, trajectory: torch.Tensor) -> Rollout:
        """Execute a commanded (T, r) trajectory and return what happened."""
        ...


class StopRun(RuntimeError):
    """Raised by a task to end the run (not to record a failed rollout), e.g. when nobody is left
    to answer; everything executed so far is kept and the run can be resumed."""


def metric_names(task) -> tuple[str, ...]:
    """The per-rollout metrics a task declares (``task.metric_names``), e.g. ``("distance_m",)``.

    A task may declare metrics, recorded as history.csv columns after the reward, by giving
    ``metric_names`` and ``metrics(trajectory, reward) -> dict`` (used for recorded motions such
    as the demonstrations and for whatever a rollout's ``info`` does not report), and ``goals``:
    ``{"1cm": ("distance_m", 0.01)}`` (reached when the metric falls below the threshold),
    which the summaries count executions to. Tasks without them are summarised by their reward.
    """
    return tuple(getattr(task, "metric_names", ()))


def metrics_of(task, trajectory, reward: float, info: dict | None = None) -> dict:
    """The declared metrics of one motion: from ``info`` where reported, else ``task.metrics``."""
    names = metric_names(task)
    info = info or {}
    missing = [name for name in names if name not in info]
    computed = task.metrics(trajectory, reward) if missing and hasattr(task, "metrics") else {}
    return {name: info.get(name, computed.get(name)) for name in names}


def metric_label(task, name: str, value: float) -> str:
    """How the task writes one value of its metric ``name`` for a person (``task.metric_label``,
    e.g. ``"0.84 cm"``), else ``"name value"``."""
    label = getattr(task, "metric_label", None)
    return label(name, value) if label is not None else f"{name} {value:.4g}"


def goals_of(task) -> dict[str, tuple[str, float]]:
    """The task's goals: name -> (metric, threshold below which it is reached)."""
    return dict(getattr(task, "goals", {}))


def jsonable_info(info: dict, name: str = "info") -> dict:
    """``info`` with only JSON values: numpy and torch scalars/arrays become numbers and lists.

    Keys must be strings; values may be None, bools, numbers, strings, lists/tuples and dicts of
    them, numpy scalars and arrays, and torch tensors (any nesting).

    Raises:
        ValueError: naming the key (``name`` is the dict's own name in the message), for a
            non-string key or a value of another type.
    """
    if not isinstance(info, dict):
        raise ValueError(f"{name} must be a dict, got {type(info).__name__}")
    return {_info_key(k, name): _jsonable(v, f"{name}[{k!r}]") for k, v in info.items()}


def _info_key(key, name: str) -> str:
    if not isinstance(key, str):
        raise ValueError(f"{name} key {key!r} has type {type(key).__name__}; keys must be strings")
    return str(key)


def _jsonable(value, name: str):
    if value is None or type(value) in (bool, int, float, str):
        return value
    scalar = plain_scalar(value)
    if is_scalar(scalar):
        return scalar
    if torch.is_tensor(value):
        if value.is_complex():
            raise ValueError(f"{name} is a complex tensor, which JSON cannot hold")
        return _jsonable(value.detach().cpu().tolist(), name)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biufU":
            raise ValueError(f"{name} is a numpy array of dtype {value.dtype}; only numbers, bools and strings "
                             "are allowed")
        return _jsonable(value.tolist(), name)
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, f"{name}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        return {_info_key(k, name): _jsonable(v, f"{name}[{k!r}]") for k, v in value.items()}
    raise ValueError(f"{name} has type {type(value).__name__}; info values must be numbers, bools, strings, "
                     "None, lists or dicts (numpy and torch values are converted)")


def context_of(task) -> torch.Tensor | None:
    """The task's context (C,) as float64, or None for a task without one."""
    context = getattr(task, "context", None)
    return None if context is None else as_tensor(context, "task.context", ndim=1)


def context_scale_of(task, context: torch.Tensor) -> torch.Tensor:
    """``task.context_scale`` (a number or (C,)) as (C,); 1 per context unit if the task has none."""
    scale = as_tensor(getattr(task, "context_scale", 1.0), "task.context_scale", ndim=(0, 1))
    scale = scale.expand(context.shape[0]).clone()
    if not (scale > 0).all():
        raise ValueError(f"task.context_scale must be positive, got {scale.tolist()}")
    return scale


def via_points_of(task, demos) -> tuple[torch.Tensor, torch.Tensor]:
    """``task.via_points(demos)``: phases (K,) and points (K, r) a path for the task's context
    should pass; ValueError for a task that offers none."""
    via = task.via_points(demos) if hasattr(task, "via_points") else None
    if via is None:
        raise ValueError(f"via_point_hint: the task {type(task).__name__} offers no via-points for its context")
    return via

