"""Reading earlier runs' finished trials for a warm start.

    >>> earlier = read_earlier_runs(["runs/bowl_a", "runs/bowl_b"], n_basis=11, n_dof=3, context=bowl)
    >>> method.warm_start(earlier)        # a method with supports_warm_start = True
"""

from __future__ import annotations

from pathlib import Path

import torch

from torchlatent._checks import DTYPE, as_tensor
from torchlatent.methods.warm_start import WarmStart
from torchlatent.study.records import DIRECTIONS, MAX_REWARD, is_finite_number, sign_of
from torchlatent.study.run_directory import RunDirectory, RunDirectoryError


def read_earlier_runs(directories, n_basis: int, n_dof: int, context, context_scale=None,
                      first=None) -> WarmStart:
    """The finished trials of earlier runs (failed ones left out) for a run at ``context``.

    The rewards are what each run's method maximised: a run that minimised (``direction``
    ``"minimize"`` in its study.json) gives its costs negated.

    Args:
        directories: run (study) directories of any method, same demonstrations or not.
        n_basis, n_dof: the new run's ProMP layout; runs with another one are refused.
        context: (C,) the new run's context; context_scale: (C,) or None (ones).
        first: (K, D) first proposals, or None.

    Raises:
        ValueError: a directory that holds no study, a run without a recorded context, or one
            whose DoF layout or context dimension differs, naming the directory.
    """
    context = as_tensor(context, "context", ndim=1)
    scale = as_tensor(1.0 if context_scale is None else context_scale, "context_scale", ndim=(0, 1))
    scale = scale.expand(context.shape[0]).clone()
    D = n_basis * n_dof
    weights, rewards, contexts = [], [], []
    for directory in directories:
        run = RunDirectory(directory)
        if not run.has_study:
            raise ValueError(f"warm_start run {run.path} holds no study (study.json is missing)")
        spec = run.read_json(run.study)
        if spec.get("context") is None:
            raise ValueError(f"warm_start run {run.path} recorded no context (its task has none, or an older "
                             "version made it); it cannot warm-start a contextual run")
        entries = [e for e in run.read_jsonl(run.rollouts) if e.get("state", "complete") == "complete"]
        dims = len(entries[0]["weights"]) if entries and isinstance(entries[0].get("weights"), list) else D
        if spec.get("n_basis") != n_basis or dims != D:
            raise ValueError(f"warm_start run {run.path} has {dims // spec.get('n_basis', 1)} DoF x "
                             f"{spec.get('n_basis')} basis functions, this run {n_dof} x {n_basis}: runs of "
                             "another robot or DoF layout cannot warm-start it")
        direction = spec.get("direction", "maximize")
        if direction not in DIRECTIONS:
            raise ValueError(f"warm_start run {run.path}: study.json direction must be one of "
                             f"{', '.join(DIRECTIONS)}, got {direction!r}")
        if len(spec["context"]) != context.shape[0]:
            raise ValueError(f"warm_start run {run.path} has a context of {len(spec['context'])} values, this "
                             f"run {context.shape[0]}")
        for line, entry in enumerate(entries, start=1):
            _check_entry(entry, D, context.shape[0], f"warm_start run {run.path}: rollouts.jsonl entry {line}")
            weights.append(entry["weights"])
            rewards.append(sign_of(direction) * entry["reward"])
            contexts.append(entry.get("context", spec["context"]))
    as_t = lambda values, shape: torch.tensor(values, dtype=DTYPE).reshape(shape)
    first = torch.empty(0, D, dtype=DTYPE) if first is None else as_tensor(first, "first", ndim=2)
    return WarmStart(as_t(weights, (-1, D)), as_t(rewards, (-1,)), as_t(contexts, (-1, context.shape[0])),
                     context, scale, first)



def _check_entry(entry, n_weights: int, n_context: int, where: str) -> None:
    """ValueError naming ``where`` unless the entry has a finite reward of magnitude at most
    MAX_REWARD, ``n_weights`` finite weights and (if it has one) a context of ``n_context`` numbers."""
    reward = entry.get("reward")
    if not is_finite_number(reward) or abs(reward) > MAX_REWARD:
        raise ValueError(f"{where}: the reward must be a finite number of magnitude at most {MAX_REWARD:g}, "
                         f"got {reward!r}")
    for key, size in (("weights", n_weights), ("context", n_context)):
        values = entry.get(key, [0.0] * size if key == "context" else None)
        if (not isinstance(values, list) or len(values) != size
                or not all(is_finite_number(v) for v in values)):
            raise ValueError(f"{where}: {key} must be a list of {size} finite numbers")


def resolve_runs(directories, own=None) -> list[str]:
    """``directories`` as resolved paths; the run's own directory among them is refused."""
    if isinstance(directories, (str, Path)):
        raise ValueError(f"warm_start must be a list of run directories, got {directories!r}")
    paths = [str(Path(d).resolve()) for d in directories]
    if own is not None and str(Path(own).resolve()) in paths:
        raise RunDirectoryError(f"warm_start lists the run's own directory {own}")
    return paths
