"""A study: the ask/tell loop on disk, driven by the user's code (a robot script, ROS, a shell).

    study = Study.create("runs/robot", demos, demo_rewards, method="mi-gplvm", n_seed=10, seed=0)
    trial = study.ask()                      # trial.number, .trajectory (T, r), .weights, .point
    study.tell(trial.number, reward)         # on disk (fsync) before it returns
    study = Study.load("runs/robot")         # in any process, later

A study may have a context (``context=``, e.g. the bowl centre; recorded with every trial) and
be warm-started from earlier studies at other contexts (``warm_start=[dir, ...]``, see
:mod:`torchlatent.bo.contextual`) and/or start with the ProMP conditioned on via-points
(``via_points=(t, y)``, :meth:`torchlatent.primitives.promp.ProMP.condition`).

Files (see :class:`torchlatent.study.run_directory.RunDirectory`): ``study.json`` (method, options,
seed), ``demos.npz`` (demonstrations and their rewards), ``rollouts.jsonl`` (every finished
trial, append-only: the source of truth), ``method_state.pt`` (the method's state after the last
ask or tell, replaced atomically), ``history.csv``; kept by a storage
(:mod:`torchlatent.study.storage`; in memory for ``directory=None``). Every ask and tell runs
under the directory's lock, checks the run id and first catches up with what other processes
wrote; a tell commits at one point (see :class:`Study`). Asking while trials are pending
returns them again (a crashed client re-asks and gets the same motion).
"""

from __future__ import annotations

import contextlib
import json
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import torch

from torchlatent._checks import DTYPE, as_tensor, check_positive_int
from torchlatent.methods import Method, Proposal, make_method, registry, warm_start_method
from torchlatent.primitives.demos import DemoSet
from torchlatent.runtime import torch_threads
from torchlatent.study.earlier_runs import read_earlier_runs, resolve_runs
from torchlatent.study.journal import (
    FORMAT,
    StudyView,
    check_entry,
    check_executed_shape,
    check_recordable,
    check_reward_value,
    make_entry,
    pending_trial,
)
from torchlatent.study.records import DIRECTIONS, sign_of
from torchlatent.study.run_directory import RunDirectoryError
from torchlatent.study.storage import open_storage
from torchlatent.tasks.base import jsonable_info


@dataclass
class Trial:
    """One motion of a study.

    Attributes:
        number: the trial's number (= the rollout index of history.csv), from 0.
        phase: ``"seed"``, ``"hint"`` (a via-point proposal) or ``"search"``.
        weights: (D,) ProMP weights; point: the method's search point.
        trajectory: (T, r) commanded trajectory.
        state: ``"pending"``, ``"complete"`` or ``"failed"``.
        reward, executed (T', r), info, wall_time (s since the study was created): once finished.
        context: (C,) the study's context, or None.
    """

    number: int
    phase: str
    weights: torch.Tensor
    point: torch.Tensor
    trajectory: torch.Tensor
    state: str = "pending"
    reward: float | None = None
    executed: torch.Tensor | None = None
    info: dict = field(default_factory=dict)
    wall_time: float | None = None
    context: torch.Tensor | None = None

    def __repr__(self) -> str:  # the tensors by shape: a (100, 7) trajectory is not printed
        reward = "" if self.reward is None else f", reward={self.reward!r}"
        return (f"Trial(number={self.number}, phase={self.phase!r}, state={self.state!r}{reward}, "
                f"trajectory=<{tuple(self.trajectory.shape)}>, weights=<{tuple(self.weights.shape)}>)")


class Study(StudyView):
    """The ask/tell loop of one method on one set of demonstrations; see the module docstring.

    Build with :meth:`create` or :meth:`load`. The trials live in a storage
    (:mod:`torchlatent.study.storage`): a run directory, or memory for ``directory=None``.

    The commit rule: a tell validates everything that can be refused (the reward, the executed
    trajectory, info and its metrics, their serialisation) before it appends the trial's line
    to rollouts.jsonl, the one commit point; an append that fails is rolled back and the tell
    raises. What follows (the history.csv row, method_state.pt) is derived: if writing it fails
    the tell still returns (with a warning) and it is rebuilt from rollouts.jsonl on the next
    session or open.
    """

    def __init__(self, storage, spec: dict, data: DemoSet, method: Method | None = None):
        self.storage, self.spec, self.data, self.method = storage, spec, data, method
        self.trials: list[Trial] = []  # finished trials in the order they finished
        self.context = None if spec.get("context") is None else torch.tensor(spec["context"], dtype=DTYPE)
        self.direction = spec.get("direction", "maximize")  # studies of earlier versions maximise
        self.sign = sign_of(self.direction)  # the method maximises sign * reward
        self._worst = float((self.sign * data.rewards).min())  # the method's worst score so far
        self._stale = False  # a write after a commit or an ask failed: catch up at the next session
        storage.attach(spec, len(data))

    # ------------------------------------------------------------------ construction
    @classmethod
    @torch_threads()
    def create(cls, directory, demos, demo_rewards, method: str = "mi-gplvm", n_seed: int = 10, seed: int = 0,
               n_basis: int = 11, budget: int | None = None, metric_names=(), goals=None, demo_metrics=None,
               label: str | None = None, overwrite: bool = False, context=None, context_scale=None, warm_start=(),
               via_points=None, direction: str = "maximize", n_trials: int | None = None,
               search_budget: int | None = None, **options) -> "Study":
        """Fit the method to the demonstrations and write a new study.

        Args:
            directory: the run directory (created; a directory of other files is refused), a
                storage (:mod:`torchlatent.study.storage`), or None for a study in memory.
            demos: (N, T, r) demonstrations; demo_rewards: (N,) their rewards.
            method: a registered method name (:func:`torchlatent.methods.base.registry`).
            n_trials: all trials (seed trials included) after which ``ask`` refuses; None (and no
                ``search_budget``): no end.
            search_budget: or the search trials after the ``n_seed`` seed trials (then ``n_trials``
                = ``n_seed + search_budget``), what the config key ``budget``, ``optimize(budget=)``
                and ``torchlatent study RUN --budget N`` count.
            budget: the old name of ``n_trials`` (all trials), still accepted with a
                DeprecationWarning; give at most one of ``n_trials``, ``search_budget``, ``budget``.
            metric_names, goals, demo_metrics: the task's metrics (:func:`torchlatent.tasks.base.metric_names`),
                goals and the demos' metric values, for history.csv and summaries.
            label: the method column of history.csv (default: the method name).
            context: (C,) the study's context (e.g. the bowl centre), recorded with every trial.
            context_scale: (C,) or a number: the length over which contexts share what is learned
                (:class:`torchlatent.bo.contextual.ContextualOptimizer`); default 1 per context unit.
            warm_start: earlier run directories whose trials, at their contexts, warm-start the
                method (:mod:`torchlatent.bo.contextual`); needs ``context``. ``[]``: none.
            via_points: ``(t, y)`` (phases (K,), points (K, r)): the ProMP conditioned on passing
                through them is the first trial (phase ``"hint"``).
            direction: ``"maximize"`` (rewards, higher is better) or ``"minimize"`` (the
                ``demo_rewards`` and told values are costs, lower is better). The method always
                maximises; a cost is negated on its way in and nothing else is: trials, history.csv,
                rollouts.jsonl, ``best_trial`` and the summaries hold the values as told. Kept in
                study.json, so a reloaded study minimises too.
            options: the method's own options.

        Raises:
            ValueError: a method that cannot be warm-started, an earlier run of another DoF
                layout or without a context, warm_start without a context.
        """
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
        data = DemoSet(demos, demo_rewards, n_basis)
        instance = make_method(method, data.weights, sign_of(direction) * data.rewards, seed=seed, n_seed=n_seed,
                               **options)
        budget = _n_trials(n_trials, search_budget, budget, n_seed)
        context = None if context is None else as_tensor(context, "context", ndim=1)
        storage = open_storage(directory)
        runs = resolve_runs(warm_start, own=storage.path)
        if runs and context is None:
            raise ValueError("warm_start needs the study's context (context=...; a task with a context)")
        first = None if via_points is None else data.promp.condition(*via_points).mu_w[None]
        if runs or first is not None:
            here = torch.empty(0, dtype=DTYPE) if context is None else context
            warm_start_method(instance, read_earlier_runs(runs, n_basis, data.promp.n_dof, here, context_scale, first))
        spec = {"format": FORMAT, "method": method, "options": instance.options, "seed": seed, "n_seed": n_seed,
                "n_basis": n_basis, "budget": budget, "direction": direction, "metric_names": list(metric_names),
                "goals": {k: list(v) for k, v in (goals or {}).items()},
                "labels": {"method": label or method, "seed": seed}, "created": time.time(),
                "context": None if context is None else context.tolist(), "warm_start": runs,
                "via_points": None if via_points is None else [as_tensor(v, "via_points").tolist() for v in via_points]}
        storage.prepare(overwrite)
        study = cls(storage, spec, data, instance)
        arrays = {"rewards": data.rewards.numpy(), **{f"demo_{i}": d.numpy() for i, d in enumerate(data.trajectories)}}
        storage.create(spec, arrays, data.rewards.tolist(), demo_metrics or [{} for _ in range(len(data))],
                       study._state)
        return study

    @classmethod
    @torch_threads()
    def load(cls, directory, read_only: bool = False) -> "Study":
        """Reopen the study in ``directory`` (in any process). ``read_only`` takes no lock and
        writes nothing (a torn last line of rollouts.jsonl is then only skipped)."""
        storage = open_storage(directory)
        spec, (demos, rewards) = storage.read_study(FORMAT, SPEC_KEYS)
        if spec.get("direction", "maximize") not in DIRECTIONS:
            raise RunDirectoryError(f"{storage.path} study.json: direction must be one of {', '.join(DIRECTIONS)}, "
                                    f"got {spec['direction']!r}; the run directory is damaged")
        study = cls(storage, spec, DemoSet(demos, rewards, spec["n_basis"]))
        if read_only:
            study._catch_up()
        else:
            with storage.session():
                study._catch_up(repair=True)
        return study

    # ------------------------------------------------------------------ ask / tell
    def ask(self, n: int | None = None) -> Trial | list[Trial]:
        """The next trial (``n=None``), or a batch of up to ``n``: pending trials first, then new ones.

        A batch is shorter than ``n`` when the budget ends first, or when the method cannot
        propose more before its next tell (:meth:`torchlatent.methods.Method.ask_limit`): with
        fewer seed trials left than asked for, before the surrogate has two rewards, the batch is
        the remaining seed trials alone, and the search trials come once those are told; with
        the surrogate's rewards in, the seed trials and then search trials (a REPS or CMA-ES
        generation likewise ends a batch).

        Raises:
            ValueError: the study has used its whole ``budget``.
        """
        count = 1 if n is None else check_positive_int(n, "n")
        with self._session():
            trials = [self._trial(p) for p in sorted(self.method.pending.values(), key=lambda p: p.id)][:count]
            budget = self.spec["budget"]
            new = count - len(trials)
            if budget is not None:
                new = min(new, budget - self.method.n_proposed)
            if new > 0:
                new = _within(new, self.method.ask_limit())
            if new > 0:
                self._stale = True
                trials += [self._trial(p) for p in self.method.ask(new)]
                self.storage.save_state(self._state)
                self._stale = False
            if not trials and budget is not None and self.method.n_proposed >= budget:
                raise ValueError(f"the study has used its whole budget of {budget} trials")
            if not trials:  # not reached by the built-in methods: a limit of 0 comes with pending trials
                raise ValueError(f"method {self.spec['method']!r} can propose no new trial before its pending "
                                 "trials are told")
        return trials[0] if n is None else trials

    def tell(self, number: int, reward: float, executed=None, info: dict | None = None) -> Trial:
        """Record the reward (and optionally the executed (T', r) trajectory and extras) of a
        pending trial; on disk before it returns (see the commit rule in the class docstring).

        Raises:
            ValueError: an unknown or already finished trial, a reward that is not a finite real
                number (Python, numpy or 0-d torch) of magnitude at most 1e150, an executed
                trajectory of the wrong shape, info that is not JSON-like or holds a non-finite
                number, a metric (``metric_names``) that is not a finite number; nothing is
                recorded then.
        """
        return self._finish(number, check_reward(reward), executed, info, failed=False)

    def fail(self, number: int, error: str) -> Trial:
        """Record a pending trial as failed: the method is told the worst reward seen so far
        (demonstrations included; the highest cost when minimising), so that it moves away from
        that motion."""
        return self._finish(number, None, None, {"failed": True, "error": str(error)}, failed=True)

    def check_info(self, info: dict | None) -> dict:
        """``info`` as it would be recorded, or ValueError naming the key that cannot be: not
        JSON-like, a non-finite number anywhere, a metric that is not a finite number."""
        return check_recordable(jsonable_info(dict(info or {})), self.spec["metric_names"])

    def _finish(self, number: int, reward, executed, info, failed: bool) -> Trial:
        number = check_positive_int(number, "trial", minimum=0)
        info = self.check_info(info)
        with self._session():
            proposal = self.method.pending.get(number)
            if proposal is None:
                done = any(t.number == number for t in self.trials)
                raise ValueError(f"trial {number} is {'already finished' if done else 'unknown (never asked)'}")
            trial = self._trial(proposal)
            if executed is None:
                executed = trial.trajectory
            executed = as_tensor(executed, "executed", ndim=2)
            check_executed_shape(tuple(executed.shape), trial.trajectory.shape[1])
            if not torch.isfinite(executed).all():
                raise ValueError("executed holds non-finite values")
            trial.reward = self.sign * self._worst if failed else reward
            trial.state, trial.executed, trial.info = ("failed" if failed else "complete"), executed, info
            trial.wall_time = time.time() - self.spec["created"]
            line = json.dumps(_entry(trial), allow_nan=False)
            self.storage.commit(line)  # the commit point: rolled back if it fails
            self._stale = True
            self._apply(trial, proposal)
            try:
                self.storage.record(trial, self._state)
            except (OSError, ValueError) as err:
                warnings.warn(f"trial {number} is recorded, but writing what follows from it failed "
                              f"({type(err).__name__}: {err}); history.csv and method_state.pt are rebuilt "
                              "from rollouts.jsonl next time", RuntimeWarning, stacklevel=3)
                return trial
            self._stale = False
        return trial

    def _apply(self, trial: Trial, proposal: Proposal) -> None:
        score = self.sign * trial.reward  # what the method maximises
        self.method.tell([proposal], torch.tensor([score], dtype=DTYPE))
        self._worst = min(self._worst, score)
        self.trials.append(trial)

    # ------------------------------------------------------------------ views
    @property
    def pending(self) -> list[Trial]:
        """Trials asked for and not yet told, by number."""
        return [self._trial(p) for p in sorted(self.method.pending.values(), key=lambda p: p.id)]

    @property
    def search_budget(self) -> int | None:
        """The trials after the ``n_seed`` seed trials (what the config key ``budget`` counts)."""
        return None if self.spec["budget"] is None else self.spec["budget"] - self.spec["n_seed"]

    @torch_threads()
    def peek(self) -> Trial | None:
        """The trial ``ask`` would return next, computed without writing anything (None when the
        budget is used up). The study object must not be used for ask/tell afterwards."""
        if self.method.pending:
            return self.pending[0]
        if self.budget is not None and self.method.n_proposed >= self.budget:
            return None
        return self._trial(self.method.ask(1)[0])

    def _trial(self, proposal: Proposal) -> Trial:
        trajectory = self.data.promp.trajectory(proposal.weights, self.data.n_steps)
        return Trial(proposal.id, proposal.phase, proposal.weights, proposal.point, trajectory, context=self.context)

    # ------------------------------------------------------------------ persistence
    @contextlib.contextmanager
    def _session(self):
        """The storage's exclusive access for one ask or tell, caught up with the files first; the
        method computes on one torch thread, as in the run loop, so that a study's proposals do not
        depend on the calling process's thread count."""
        with torch_threads(), self.storage.session() as changed:
            if changed or self._stale:
                self._catch_up(repair=True)
            yield

    def _state(self) -> dict:
        """The method's state; ``pending_trials`` (JSON) go to pending.json, not method_state.pt."""
        pending = [pending_trial(t.number, t.phase, t.point.tolist(), t.weights.tolist(), t.trajectory.tolist(),
                                 None if t.context is None else t.context.tolist()) for t in self.pending]
        return {"n_finished": len(self.trials), "method": self.method.state_dict(), "pending_trials": pending}

    def _new_method(self) -> Method:
        spec = self.spec
        options = registry()[spec["method"]].stored_options(spec["options"])
        return make_method(spec["method"], self.data.weights, self.sign * self.data.rewards, seed=spec["seed"],
                           n_seed=spec["n_seed"], **options)

    def _catch_up(self, repair: bool = False) -> None:
        """Bring the method and the trials in line with the storage (written by any process);
        with ``repair`` also the derived files (state after the last trial, history.csv)."""
        state, entries = self.storage.read(repair=repair)
        where = getattr(self.storage, "path", None) or "the study"
        self.method, self.trials, self._worst = self._new_method(), [], float((self.sign * self.data.rewards).min())
        try:
            self.method.load_state_dict(state["method"])
        except Exception as err:  # a state of another method or a damaged one
            raise RunDirectoryError(f"{where}: method_state.pt does not fit the method {self.spec['method']} "
                                    f"({type(err).__name__}: {err}); the run directory is damaged") from None
        for k, entry in enumerate(entries):
            trial = _trial_from_entry(entry, f"{where} rollouts.jsonl line {k + 1}")
            if k < state["n_finished"]:
                self.trials.append(trial)
                self._worst = min(self._worst, self.sign * trial.reward)
                continue
            proposal = self.method.pending.get(trial.number)  # told, but the state after it was not saved
            if proposal is None or not torch.equal(proposal.weights, trial.weights):
                raise RunDirectoryError(f"{where} rollouts.jsonl trial {trial.number} does not match the method's "
                                        "state")
            self._apply(trial, proposal)
        if repair and state["n_finished"] < len(entries):
            self.storage.save_state(self._state)
        if repair:
            self.storage.repair(self.trials)
        self._stale = False

    # ------------------------------------------------------------------ several workers, longer studies
    def ask_new(self, n: int | None = None) -> Trial | list[Trial]:
        """New trials only (``n=None``: one), for a worker that wants its own motion while others
        execute theirs: the pending trials are not handed out again but passed to the acquisition
        as pending points, so the new ones keep away from them. (``ask`` re-asks pending trials
        first, the safe choice after a crash.) As with :meth:`ask`, a batch is shorter than
        ``n`` when the method cannot propose more before its next tell (the last seed trials
        before the surrogate has two rewards).

        Raises:
            ValueError: the budget leaves fewer than ``n`` new trials, or the method can propose
                none before pending trials are told (none is then asked).
        """
        count = 1 if n is None else check_positive_int(n, "n")
        with self._session():
            budget = self.spec["budget"]
            left = None if budget is None else budget - self.method.n_proposed
            if left is not None and left < count:
                raise ValueError(f"the study's budget of {budget} trials leaves {left} new trials, not {count} "
                                 "(extend it with Study.extend or torchlatent study RUN --budget N)")
            count = _within(count, self.method.ask_limit())
            if count == 0:
                raise ValueError(f"method {self.spec['method']!r} can propose no new trial before trials "
                                 f"{[t.number for t in self.pending]} are told (the seed trials' rewards, or "
                                 "a generation's, come first)")
            self._stale = True
            trials = [self._trial(p) for p in self.method.ask(count)]
            self.storage.save_state(self._state)
            self._stale = False
        return trials[0] if n is None else trials

    def extend(self, n: int) -> int:
        """Add ``n`` trials to the budget (study.json replaced atomically); returns the new budget.
        Other processes' live ``Study`` objects see it once they load the study again.

        Raises:
            ValueError: ``n`` not a positive int; a study without a budget (it has no end).
        """
        n = check_positive_int(n, "n")
        with self._session():
            spec = self.storage.read_spec() or self.spec
            if spec["budget"] is None:
                raise ValueError("the study has no budget to extend (budget=None: it has no end)")
            spec = {**spec, "budget": spec["budget"] + n}
            self.storage.write_spec(spec)
            self.spec = spec
        return spec["budget"]

    def __repr__(self) -> str:
        where = "in memory" if self.storage.path is None else str(self.storage.path)
        direction = "" if self.direction == "maximize" else f", direction={self.direction!r}"
        return (f"Study({where}, method={self.spec['method']!r}, finished={self.n_finished}, "
                f"pending={len(self.method.pending)}, budget={self.budget}{direction})")


SPEC_KEYS = ("method", "options", "seed", "n_seed", "n_basis", "budget", "metric_names", "goals", "labels",
             "created")


def _n_trials(n_trials, search_budget, budget, n_seed: int) -> int | None:
    """All trials of a new study from the one of ``n_trials``, ``search_budget`` (after the
    ``n_seed`` seed trials) and ``budget`` (the old name of ``n_trials``) that is given."""
    given = [name for name, value in (("n_trials", n_trials), ("search_budget", search_budget), ("budget", budget))
             if value is not None]
    if len(given) > 1:
        raise ValueError(f"give one of n_trials (all trials) and search_budget (after the seed trials), got "
                         f"{' and '.join(given)} (budget is the old name of n_trials)")
    if budget is not None:
        warnings.warn("Study.create(budget=...) counts all trials, seed trials included; it is named n_trials now "
                      "(search_budget=... counts the search trials alone, as the config key budget does)",
                      DeprecationWarning, stacklevel=3)
        return check_positive_int(budget, "budget")
    if search_budget is not None:
        return check_positive_int(n_seed + check_positive_int(search_budget, "search_budget", minimum=0),
                                  "n_seed + search_budget")
    return None if n_trials is None else check_positive_int(n_trials, "n_trials")


def _within(n: int, limit: int | None) -> int:
    """``n``, at most ``limit`` (None: no limit)."""
    return n if limit is None else min(n, limit)


def check_reward(reward) -> float:
    """``reward`` as a float: a real number (Python, numpy or a 0-d/1-element torch tensor or
    numpy array), finite, of magnitude at most ``MAX_REWARD``; else ValueError."""
    value = reward
    if torch.is_tensor(reward) and reward.numel() == 1:
        value = reward.item()
    elif isinstance(reward, np.ndarray | np.generic) and reward.size == 1:
        value = reward.item()
    return check_reward_value(value, reward)


def _entry(trial: Trial) -> dict:
    return make_entry(trial.number, trial.phase, trial.reward, trial.wall_time, trial.state, trial.info,
                      trial.point.tolist(), trial.weights.tolist(), trial.trajectory.tolist(), trial.executed.tolist(),
                      None if trial.context is None else trial.context.tolist())


def _trial_from_entry(entry: dict, where: str) -> Trial:
    """The trial of a rollouts.jsonl entry, or RunDirectoryError naming ``where``."""
    state = check_entry(entry, where)
    context = entry.get("context")
    try:
        as_t = lambda x: torch.tensor(x, dtype=DTYPE)
        return Trial(int(entry["rollout"]), str(entry["phase"]), as_t(entry["weights"]), as_t(entry["point"]),
                     as_t(entry["commanded"]), state, float(entry["reward"]), as_t(entry["executed"]),
                     entry["info"], entry["wall_time"], None if context is None else as_t(context))
    except (TypeError, ValueError, RuntimeError) as err:
        raise RunDirectoryError(f"{where} cannot be read ({err})") from None
