"""The one driver of every method: ask -> task.rollout -> tell until the budget is spent."""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable

import torch
from tqdm.auto import tqdm

from torchlatent._checks import check_choice, check_positive_int
from torchlatent.models.latent_model import LatentModel
from torchlatent.primitives.demos import DemoSet, as_demo_list
from torchlatent.runtime import seeded, torch_threads
from torchlatent.study.history import History, RolloutRecord
from torchlatent.study.parallel import RolloutPool
from torchlatent.study.records import is_finite_number
from torchlatent.study.storage import open_storage
from torchlatent.study.study import Study, Trial, check_reward
from torchlatent.tasks.base import (
    StopRun,
    Task,
    context_of,
    context_scale_of,
    goals_of,
    metric_label,
    metric_names,
    metrics_of,
    via_points_of,
)

Callback = Callable[[RolloutRecord, History], None]
ON_FAILURE = ("penalise", "stop")


def optimize(task: Task, demos, method: str = "mi-gplvm", budget: int = 40, n_seed: int = 10, seed: int = 0,
             directory=None, n_basis: int = 11, on_failure: str = "penalise", callback: Callback | None = None,
             progress: bool = True, demo_rewards=None, label: str | None = None, overwrite: bool = False,
             batch_size: int = 1, workers: int = 1, warm_start=(), via_point_hint: bool = False,
             direction: str = "maximize", **options) -> History:
    """Improve a motion on ``task`` with a registered method.

    The demos' rewards come from ``task.reward`` (or ``demo_rewards``); the method is fitted to
    them; then batches of ``batch_size`` trials are asked, executed and told until
    ``n_seed + budget`` rollouts are done (every method gets the same number of executions). A
    rollout that raises, returns a non-finite reward (or one beyond 1e150) or an info that cannot be
    recorded (:meth:`Study.check_info`: NaN, a metric that is not a number; the error names the key)
    is a failed trial (the method is told
    the worst reward so far) unless ``on_failure="stop"``; :class:`torchlatent.tasks.base.StopRun`
    ends the run.

    A batch is executed by ``task.rollout_batch(trajectories)`` if the task has it (a list of
    :class:`torchlatent.Rollout`, an exception instance for a rollout that failed), by
    ``workers`` processes each holding a copy of the task (:class:`torchlatent.study.parallel.RolloutPool`),
    or one rollout after the other. Either way the trials are told in the order they were
    proposed, so a seed gives one history whatever the number of workers.

    Args:
        task: a :class:`torchlatent.Task`.
        demos: (N, T, r) demonstrations.
        method: a registered method name (``mi-gplvm``, ``gplvm``, ``reps``, ``cmaes``, ``bo-full``, ...).
        budget: search rollouts after the ``n_seed`` seed rollouts.
        directory: write the run there as a :class:`torchlatent.Study` (resumed if one is there);
            None keeps it in memory.
        callback: called as ``callback(record, history)`` after every rollout.
        progress: show a tqdm bar with the best reward (and the task's first metric).
        batch_size: trials asked at once (q-batch acquisition for the surrogate methods; a
            population method's batch never spans two of its generations).
        workers: processes executing a batch's rollouts (1: in this process).
        warm_start: earlier run directories (any method, at other contexts) whose trials
            warm-start the method (:mod:`torchlatent.bo.contextual`); needs ``task.context``.
            ``[]`` is no warm start, bit for bit.
        via_point_hint: first execute the ProMP conditioned on ``task.via_points(demos)``
            (:meth:`torchlatent.primitives.promp.ProMP.condition`), e.g. the feeding task's bowl centre.
        direction: ``"minimize"`` for a task whose reward is a cost (lower is better); the method
            is told its negative, everything else keeps the task's values (:meth:`Study.create`).
            A study reloaded from ``directory`` keeps the direction it was created with.
        options: the method's own options (e.g. ``latent_dim=4, kappa=1.0`` for ``mi-gplvm``).

    Returns:
        The :class:`History` of the run; the same seed gives the same history.

    Example:
        >>> history = optimize(FeedingTask(), demos, method="mi-gplvm", budget=40, seed=0)
        >>> history.best().info["distance_m"]
    """
    budget = check_positive_int(budget, "budget", minimum=0)
    batch_size = check_positive_int(batch_size, "batch_size")
    workers = check_positive_int(workers, "workers")
    check_choice(on_failure, "on_failure", ON_FAILURE)
    if workers > 1 and hasattr(task, "rollout_batch"):
        raise ValueError(f"workers={workers}: the task executes its batches itself (task.rollout_batch); "
                         "leave workers at 1")
    total = n_seed + budget
    storage = open_storage(directory)
    with torch_threads(), seeded(seed), storage.hold(), _rollout_pool(task, workers) as pool:
        study = _open_study(task, demos, method, n_seed, seed, storage, n_basis, total, demo_rewards, label,
                            overwrite, options, warm_start, via_point_hint, direction)
        history = history_of(study)
        done = study.n_finished >= total  # a finished run reloaded: no second bar
        bar = tqdm(total=total, initial=study.n_finished, disable=not progress or done, desc="rollouts")
        try:
            while study.n_finished < total:
                trials = study.ask(_next_batch(study, batch_size, total))
                for finished in _execute_batch(task, pool, study, trials, on_failure):
                    record = _record(finished)
                    history.records.append(record)
                    bar.set_postfix(best=_label(history.best(), task), refresh=False)
                    bar.update()
                    if callback is not None:
                        callback(record, history)
        finally:
            bar.close()
    return history


def _open_study(task, demos, method, n_seed, seed, storage, n_basis, total, demo_rewards, label, overwrite,
                options, warm_start, via_point_hint, direction) -> Study:
    if storage.holds_study and not overwrite:
        return Study.load(storage)
    trajectories = as_demo_list(demos, "demos")
    if demo_rewards is None:
        demo_rewards = DemoSet.from_task(task, trajectories, n_basis).rewards
    demo_metrics = [metrics_of(task, d, float(r)) for d, r in zip(trajectories, demo_rewards)]
    context = context_of(task)
    scale = None if context is None else context_scale_of(task, context)
    return Study.create(storage, trajectories, demo_rewards, method=method, n_seed=n_seed, seed=seed,
                        n_basis=n_basis, n_trials=total, metric_names=metric_names(task), goals=goals_of(task),
                        demo_metrics=demo_metrics, label=label, overwrite=overwrite, context=context,
                        context_scale=scale, warm_start=warm_start,
                        via_points=via_points_of(task, trajectories) if via_point_hint else None,
                        direction=direction, **options)


def _rollout_pool(task, workers: int):
    """A :class:`RolloutPool` for ``workers`` > 1 (started now, so that its processes start while
    the method fits), else a context giving None."""
    return RolloutPool(task, workers) if workers > 1 else contextlib.nullcontext()


def _next_batch(study: Study, batch_size: int, total: int) -> int:
    """Trials to ask for: pending trials (of an interrupted batch) alone, as ``Study.ask``
    returns them first, so that a resumed run proposes what the uninterrupted one did; else the
    batch size within the budget and what the method can propose before its next tell."""
    if study.method.pending:
        return min(len(study.method.pending), batch_size)
    limit = study.method.ask_limit()
    return min(batch_size, total - study.n_finished, batch_size if limit is None else limit)


def _execute_batch(task, pool, study: Study, trials: list[Trial], on_failure: str):
    """Execute the trials and tell (or fail) them in order; yields each finished trial.

    Without a pool or ``task.rollout_batch`` each trial is told before the next one runs, so a
    :class:`StopRun` (or a failure with ``on_failure="stop"``) leaves the rest unexecuted.
    """
    if pool is None and not hasattr(task, "rollout_batch"):
        for trial in trials:
            yield _finish(task, study, trial, _attempt(task.rollout, trial.trajectory), on_failure)
        return
    trajectories = [t.trajectory for t in trials]
    if pool is not None:
        outcomes = pool.rollout_batch(trajectories)
    else:
        try:
            outcomes = list(task.rollout_batch(trajectories))
        except StopRun:
            raise
        except Exception as err:  # the whole batch failed
            outcomes = [err] * len(trials)
        if len(outcomes) != len(trials):
            raise ValueError(f"task.rollout_batch returned {len(outcomes)} results for {len(trials)} trajectories")
    for trial, outcome in zip(trials, outcomes):
        yield _finish(task, study, trial, outcome, on_failure)


def _attempt(function, argument):
    """``function(argument)``, or the exception it raised."""
    try:
        return function(argument)
    except Exception as err:
        return err


def _finish(task, study: Study, trial: Trial, outcome, on_failure: str) -> Trial:
    """Tell (or fail) one trial from its rollout's outcome: a Rollout or the exception raised."""
    try:
        if isinstance(outcome, BaseException):
            raise outcome
        reward = _reward_value(outcome.reward)
        if not math.isfinite(reward):
            raise FloatingPointError(f"the task returned a non-finite reward {reward!r}")
        reported = dict(outcome.info or {})
        info = {**reported, **metrics_of(task, outcome.executed, reward, reported)}
        info = study.check_info({k: v for k, v in info.items() if v is not None})
        check_reward(reward)
    except StopRun:
        raise
    except Exception as err:
        if on_failure == "stop" or isinstance(err, _BadReward):
            raise
        message = f"{type(err).__name__}: {err}"
        warnings.warn(f"rollout {trial.number} failed ({message}); recorded with the worst reward so far",
                      RuntimeWarning, stacklevel=2)
        return study.fail(trial.number, message)
    return study.tell(trial.number, reward, outcome.executed, info)


class _BadReward(ValueError):
    """A task returned a reward that is not a number: a bug in the task, not a failed rollout."""


def _reward_value(reward) -> float:
    if torch.is_tensor(reward) and reward.numel() == 1:
        reward = reward.item()
    if hasattr(reward, "item") and getattr(reward, "size", None) == 1:  # numpy scalars
        reward = reward.item()
    if isinstance(reward, bool) or not isinstance(reward, (int, float)):
        raise _BadReward(f"task.rollout must return a real number as reward, got {reward!r} "
                         f"({type(reward).__name__})")
    return float(reward)


def history_of(study: Study) -> History:
    """The :class:`History` of a study's finished trials (with the latent model, if any)."""
    method = study.method
    history = History(study.data.rewards, records=[_record(t) for t in study.trials], direction=study.direction)
    gplvm = method.latent_model
    if gplvm is not None:
        history.mi, history.demo_latent = gplvm.mi, gplvm.latent
        history.model = LatentModel(study.data.promp, gplvm, study.data.weights, study.data.n_steps)
        history.surrogate = method.surrogate
    return history


def _record(trial: Trial) -> RolloutRecord:
    return RolloutRecord(trial.number, trial.phase, trial.point, trial.weights, trial.executed, trial.trajectory,
                         trial.reward, trial.wall_time, dict(trial.info))


def _label(record: RolloutRecord, task) -> str:
    names = metric_names(task)
    if names and is_finite_number(record.info.get(names[0])):
        return metric_label(task, names[0], record.info[names[0]])
    return f"{record.reward:.4g}"


def run_latent_bo(task: Task, demos, n_iterations: int, latent_dim: int = 4, weighting: str = "sqrt",
                  n_seed: int = 10, kappa: float = 1.0, seed: int = 0, callback: Callback | None = None,
                  n_basis: int = 11, gplvm_options: dict | None = None, progress: bool = True) -> History:
    """Algorithm 1 of the paper end to end: :func:`optimize` with ``mi-gplvm`` (or ``gplvm`` for
    ``weighting="none"``).

    Demo rewards by ``task.reward``; ProMP fit; MI; MI-GPLVM; ``n_seed`` rollouts of the
    reprojections of randomly chosen demos seed the surrogate (the demos' own rewards are not
    used by it, as in the paper); then ``n_iterations`` UCB rollouts.

    Args:
        weighting: ``"sqrt"``/``"linear"`` (MI-GPLVM) or ``"none"`` (plain GPLVM).
        gplvm_options: ``mi_floor`` and ``mi_options`` (``estimator``, ``correction``).
    """
    n_iterations = check_positive_int(n_iterations, "n_iterations", minimum=0)
    options = {"latent_dim": latent_dim, "kappa": kappa}
    gplvm_options = dict(gplvm_options or {})
    if "mi_floor" in gplvm_options:
        options["mi_floor"] = gplvm_options.pop("mi_floor")
    mi_options = gplvm_options.pop("mi_options", {})
    if gplvm_options:
        raise ValueError(f"gplvm_options has unknown keys {sorted(gplvm_options)}")
    if "estimator" in mi_options:
        options["mi_estimator"] = mi_options["estimator"]
    if "correction" in mi_options:
        options["mi_correction"] = mi_options["correction"] or "none"
    if weighting == "none":
        name = "gplvm"
    else:
        name, options["weighting"] = "mi-gplvm", weighting
    return optimize(task, demos, name, n_iterations, n_seed, seed, n_basis=n_basis, callback=callback,
                    progress=progress, **options)
