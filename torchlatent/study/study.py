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
ask or tell, replaced atomically), ``history.csv``. Every ask and tell runs under the directory's
lock and first catches up with what other processes wrote. Asking while trials are pending
returns them again (a crashed client re-asks and gets the same motion).
"""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from torchlatent._checks import DTYPE, as_tensor, check_positive_int
from torchlatent.methods import Method, Proposal, make_method, warm_start_method
from torchlatent.primitives.demos import DemoSet
from torchlatent.study.earlier_runs import read_earlier_runs, resolve_runs
from torchlatent.study.records import HistoryCSV, is_finite_number
from torchlatent.study.run_directory import RunDirectory, RunDirectoryError
from torchlatent.tasks.base import jsonable_info

FORMAT = "torchlatent-study-1"
LOCK_WAIT_S = 30.0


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


class Study:
    """The ask/tell loop of one method on one set of demonstrations; see the module docstring.

    Build with :meth:`create` or :meth:`load`. ``directory=None`` keeps everything in memory.
    """

    def __init__(self, run: RunDirectory | None, spec: dict, data: DemoSet, method: Method):
        self.run, self.spec, self.data, self.method = run, spec, data, method
        self.trials: list[Trial] = []  # finished trials in the order they finished
        self.context = None if spec.get("context") is None else torch.tensor(spec["context"], dtype=DTYPE)
        self.csv = None if run is None else HistoryCSV(run.history_csv, spec["labels"]["method"],
                                                        spec["labels"]["seed"], tuple(spec["metric_names"]),
                                                        self.context)
        self._seen = None  # (inode, mtime, size) of method_state.pt as last read or written
        self._worst = float(data.rewards.min())

    # ------------------------------------------------------------------ construction
    @classmethod
    def create(cls, directory, demos, demo_rewards, method: str = "mi-gplvm", n_seed: int = 10, seed: int = 0,
               n_basis: int = 11, budget: int | None = None, metric_names=(), goals=None, demo_metrics=None,
               label: str | None = None, overwrite: bool = False, context=None, context_scale=None, warm_start=(),
               via_points=None, **options) -> "Study":
        """Fit the method to the demonstrations and write a new study.

        Args:
            directory: the run directory (created; a directory of other files is refused), or
                None for a study in memory.
            demos: (N, T, r) demonstrations; demo_rewards: (N,) their rewards.
            method: a registered method name (:func:`torchlatent.methods.base.registry`).
            budget: total trials (seed trials included) after which ``ask`` refuses; None: no end.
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
            options: the method's own options.

        Raises:
            ValueError: a method that cannot be warm-started, an earlier run of another DoF
                layout or without a context, warm_start without a context.
        """
        data = DemoSet(demos, demo_rewards, n_basis)
        instance = make_method(method, data.weights, data.rewards, seed=seed, n_seed=n_seed, **options)
        if budget is not None:
            budget = check_positive_int(budget, "budget")
        context = None if context is None else as_tensor(context, "context", ndim=1)
        runs = resolve_runs(warm_start, own=getattr(directory, "path", directory))
        if runs and context is None:
            raise ValueError("warm_start needs the study's context (context=...; a task with a context)")
        first = None if via_points is None else data.promp.condition(*via_points).mu_w[None]
        if runs or first is not None:
            here = torch.empty(0, dtype=DTYPE) if context is None else context
            warm_start_method(instance, read_earlier_runs(runs, n_basis, data.promp.n_dof, here, context_scale, first))
        spec = {"format": FORMAT, "method": method, "options": instance.options, "seed": seed, "n_seed": n_seed,
                "n_basis": n_basis, "budget": budget, "metric_names": list(metric_names),
                "goals": {k: list(v) for k, v in (goals or {}).items()},
                "labels": {"method": label or method, "seed": seed}, "created": time.time(),
                "context": None if context is None else context.tolist(), "warm_start": runs,
                "via_points": None if via_points is None else [as_tensor(v, "via_points").tolist() for v in via_points]}
        run = as_run_directory(directory)
        if run is not None and (overwrite or not run.is_run):
            run.create(overwrite=overwrite)
        study = cls(run, spec, data, instance)
        if run is None:
            return study
        with run.lock():
            if run.has_study:
                raise RunDirectoryError(f"{run.path} already holds a study")
            arrays = {f"demo_{i}": d.numpy() for i, d in enumerate(data.trajectories)}
            buffer = _npz_bytes(rewards=data.rewards.numpy(), **arrays)
            run.write_atomic(run.demos, buffer)
            run.rollouts.write_text("")
            metrics = demo_metrics or [{} for _ in range(len(data))]
            study.csv.start(data.rewards.tolist(), metrics)
            study._save_state()
            run.write_atomic(run.study, json.dumps(spec, indent=1).encode())  # last: the study now exists
        return study

    @classmethod
    def load(cls, directory, read_only: bool = False) -> "Study":
        """Reopen the study in ``directory`` (in any process). ``read_only`` takes no lock and
        writes nothing (a torn last line of rollouts.jsonl is then only skipped)."""
        run = as_run_directory(directory)
        if not run.has_study:
            raise RunDirectoryError(f"{run.path} holds no study (study.json is missing)")
        spec = run.read_json(run.study)
        if spec.get("format") != FORMAT:
            raise RunDirectoryError(f"{run.study} is not a torchlatent study of format {FORMAT}")
        data = DemoSet(*_read_demos(run.demos), spec["n_basis"])
        method = make_method(spec["method"], data.weights, data.rewards, seed=spec["seed"], n_seed=spec["n_seed"],
                             **spec["options"])
        study = cls(run, spec, data, method)
        if read_only:
            study._catch_up()
        else:
            with run.lock(LOCK_WAIT_S):
                study._catch_up(repair=True)
        return study

    # ------------------------------------------------------------------ ask / tell
    def ask(self, n: int | None = None) -> Trial | list[Trial]:
        """The next trial (``n=None``), or a batch of ``n``: pending trials first, then new ones.

        Raises:
            ValueError: the study has used its whole ``budget``.
        """
        count = 1 if n is None else check_positive_int(n, "n")
        with self._locked():
            trials = [self._trial(p) for p in sorted(self.method.pending.values(), key=lambda p: p.id)][:count]
            budget = self.spec["budget"]
            new = count - len(trials)
            if budget is not None:
                new = min(new, budget - self.method.n_proposed)
            if new > 0:
                trials += [self._trial(p) for p in self.method.ask(new)]
                self._save_state()
            if not trials:
                raise ValueError(f"the study has used its whole budget of {budget} trials")
        return trials[0] if n is None else trials

    def tell(self, number: int, reward: float, executed=None, info: dict | None = None) -> Trial:
        """Record the reward (and optionally the executed (T', r) trajectory and extras) of a
        pending trial; on disk before it returns.

        Raises:
            ValueError: an unknown or already finished trial, a reward that is not a finite number,
                an executed trajectory of the wrong shape, info that is not JSON-like.
        """
        if not is_finite_number(reward):
            kind = "" if isinstance(reward, float) else f" of type {type(reward).__name__}"
            raise ValueError(f"reward must be a finite number (a float), got {reward!r}{kind}")
        return self._finish(number, float(reward), executed, info, failed=False)

    def fail(self, number: int, error: str) -> Trial:
        """Record a pending trial as failed: the method is told the worst reward seen so far
        (demonstrations included), so that it moves away from that motion."""
        return self._finish(number, None, None, {"failed": True, "error": str(error)}, failed=True)

    def _finish(self, number: int, reward, executed, info, failed: bool) -> Trial:
        number = check_positive_int(number, "trial", minimum=0)
        info = jsonable_info(dict(info or {}))
        with self._locked():
            proposal = self.method.pending.get(number)
            if proposal is None:
                done = any(t.number == number for t in self.trials)
                raise ValueError(f"trial {number} is {'already finished' if done else 'unknown (never asked)'}")
            trial = self._trial(proposal)
            if executed is None:
                executed = trial.trajectory
            executed = as_tensor(executed, "executed", ndim=2)
            if executed.shape[1] != trial.trajectory.shape[1] or executed.shape[0] < 2:
                raise ValueError(f"executed must have shape (T >= 2, {trial.trajectory.shape[1]}), "
                                 f"got {tuple(executed.shape)}")
            trial.reward = self._worst if failed else reward
            trial.state, trial.executed, trial.info = ("failed" if failed else "complete"), executed, info
            trial.wall_time = time.time() - self.spec["created"]
            if self.run is not None:
                self.run.append_jsonl(self.run.rollouts, _entry(trial))  # the commit point
                self.csv.append(trial.number, trial.phase, trial.reward, _metrics(info, self.spec),
                                trial.wall_time, info.get("error", ""), trial.state)
            self._apply(trial, proposal)
            self._save_state()
        return trial

    def _apply(self, trial: Trial, proposal: Proposal) -> None:
        self.method.tell([proposal], torch.tensor([trial.reward], dtype=DTYPE))
        self._worst = min(self._worst, trial.reward)
        self.trials.append(trial)

    # ------------------------------------------------------------------ views
    @property
    def pending(self) -> list[Trial]:
        """Trials asked for and not yet told, by number."""
        return [self._trial(p) for p in sorted(self.method.pending.values(), key=lambda p: p.id)]

    @property
    def best_trial(self) -> Trial | None:
        """The finished trial with the highest reward (None before the first)."""
        done = [t for t in self.trials if t.state == "complete"]
        return max(done, key=lambda t: t.reward) if done else None

    @property
    def n_finished(self) -> int:
        return len(self.trials)

    @property
    def budget(self) -> int | None:
        return self.spec["budget"]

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
    def _locked(self):
        if self.run is None:
            return _Nothing()
        return _Refreshing(self)

    def _save_state(self) -> None:
        if self.run is None:
            return
        state = {"n_finished": len(self.trials), "method": self.method.state_dict()}
        self.run.write_atomic(self.run.method_state, _torch_bytes(state))
        self._seen = _stamp(self.run.method_state)

    def _catch_up(self, repair: bool = False) -> None:
        """Bring the method and the trials in line with the files (written by any process)."""
        run = self.run
        entries = run.read_jsonl(run.rollouts, required=ENTRY_KEYS, repair=repair)
        try:
            state = torch.load(run.method_state, weights_only=True) if run.method_state.exists() else None
        except Exception as err:  # a damaged or foreign file: refused without running anything in it
            raise RunDirectoryError(f"{run.method_state} cannot be read ({type(err).__name__}); "
                                    "the run directory is damaged") from None
        self.method = make_method(self.spec["method"], self.data.weights, self.data.rewards, seed=self.spec["seed"],
                                  n_seed=self.spec["n_seed"], **self.spec["options"])
        self.trials, self._worst = [], float(self.data.rewards.min())
        if state is None:
            raise RunDirectoryError(f"{run.method_state} is missing; the study cannot be reopened")
        if state["n_finished"] > len(entries):
            raise RunDirectoryError(f"{run.rollouts} holds {len(entries)} trials but the method was told "
                                    f"{state['n_finished']}: the file was cut; the study cannot be resumed")
        self.method.load_state_dict(state["method"])
        for k, entry in enumerate(entries):
            trial = _trial_from_entry(entry)
            if k < state["n_finished"]:
                self.trials.append(trial)
                self._worst = min(self._worst, trial.reward)
                continue
            proposal = self.method.pending.get(trial.number)  # told, but the state after it was not saved
            if proposal is None or not torch.equal(proposal.weights, trial.weights):
                raise RunDirectoryError(f"{run.rollouts} trial {trial.number} does not match the method's state")
            self._apply(trial, proposal)
        self._seen = _stamp(run.method_state)
        if repair and state["n_finished"] < len(entries):
            self._save_state()
        if repair:
            self._repair_csv()

    def _repair_csv(self) -> None:
        """Rewrite history.csv from rollouts.jsonl when a crash came between the two appends."""
        lines = self.run.history_csv.read_text().splitlines(keepends=True) if self.run.history_csv.exists() else []
        n_demo = len(self.data)
        if len(lines) == 1 + n_demo + len(self.trials) and lines[-1].endswith("\n"):
            return
        rows = [self.csv.row(t.number, t.phase, t.reward, _metrics(t.info, self.spec), t.wall_time,
                             t.info.get("error", ""), t.state) for t in self.trials]
        buffer = io.StringIO()
        csv.writer(buffer).writerows(rows)
        self.run.write_atomic(self.run.history_csv, ("".join(lines[: 1 + n_demo]) + buffer.getvalue()).encode())

    # ------------------------------------------------------------------ several workers, longer studies
    def ask_new(self, n: int | None = None) -> Trial | list[Trial]:
        """New trials only (``n=None``: one), for a worker that wants its own motion while others
        execute theirs: the pending trials are not handed out again but passed to the acquisition
        as pending points, so the new ones keep away from them. (``ask`` re-asks pending trials
        first, the safe choice after a crash.)

        Raises:
            ValueError: the budget leaves fewer than ``n`` new trials (none is then asked).
        """
        count = 1 if n is None else check_positive_int(n, "n")
        with self._locked():
            budget = self.spec["budget"]
            left = None if budget is None else budget - self.method.n_proposed
            if left is not None and left < count:
                raise ValueError(f"the study's budget of {budget} trials leaves {left} new trials, not {count} "
                                 "(extend it with Study.extend or torchlatent study RUN --budget N)")
            trials = [self._trial(p) for p in self.method.ask(count)]
            self._save_state()
        return trials[0] if n is None else trials

    def extend(self, n: int) -> int:
        """Add ``n`` trials to the budget (study.json replaced atomically); returns the new budget.
        Other processes' live ``Study`` objects see it once they load the study again.

        Raises:
            ValueError: ``n`` not a positive int; a study without a budget (it has no end).
        """
        n = check_positive_int(n, "n")
        with self._locked():
            spec = self.spec if self.run is None else self.run.read_json(self.run.study)
            if spec["budget"] is None:
                raise ValueError("the study has no budget to extend (budget=None: it has no end)")
            spec = {**spec, "budget": spec["budget"] + n}
            if self.run is not None:
                self.run.write_atomic(self.run.study, json.dumps(spec, indent=1).encode())
            self.spec = spec
        return spec["budget"]

    def __repr__(self) -> str:
        where = "in memory" if self.run is None else str(self.run.path)
        return (f"Study({where}, method={self.spec['method']!r}, finished={self.n_finished}, "
                f"pending={len(self.method.pending)}, budget={self.budget})")


def as_run_directory(directory) -> RunDirectory | None:
    """``directory`` as a :class:`RunDirectory` (None stays None)."""
    if directory is None or isinstance(directory, RunDirectory):
        return directory
    return RunDirectory(directory)


ENTRY_KEYS = ("rollout", "phase", "reward", "wall_time", "info", "point", "weights", "commanded", "executed")


def _entry(trial: Trial) -> dict:
    entry = {"rollout": trial.number, "phase": trial.phase, "reward": trial.reward, "wall_time": trial.wall_time,
             "state": trial.state, "info": trial.info, "point": trial.point.tolist(),
             "weights": trial.weights.tolist(), "commanded": trial.trajectory.tolist(),
             "executed": trial.executed.tolist()}
    return entry if trial.context is None else {**entry, "context": trial.context.tolist()}


def _trial_from_entry(entry: dict) -> Trial:
    as_t = lambda x: torch.tensor(x, dtype=DTYPE)
    context = entry.get("context")
    return Trial(int(entry["rollout"]), entry["phase"], as_t(entry["weights"]), as_t(entry["point"]),
                 as_t(entry["commanded"]), entry.get("state", "complete"), float(entry["reward"]),
                 as_t(entry["executed"]), entry["info"], entry["wall_time"], None if context is None else as_t(context))


def _metrics(info: dict, spec: dict) -> dict:
    return {name: info.get(name) for name in spec["metric_names"]}


class _Nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


class _Refreshing:
    """The run's lock, and a catch-up with the files if another process changed them."""

    def __init__(self, study: Study):
        self.study = study
        self.lock = study.run.lock(LOCK_WAIT_S)

    def __enter__(self):
        self.lock.__enter__()
        if _stamp(self.study.run.method_state) != self.study._seen:
            self.study._catch_up(repair=True)
        return self

    def __exit__(self, *exc):
        return self.lock.__exit__(*exc)


def _stamp(path: Path):
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_mtime_ns, st.st_size


def _torch_bytes(obj) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def _npz_bytes(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _read_demos(path: Path) -> tuple[list[torch.Tensor], torch.Tensor]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            n = sum(k.startswith("demo_") for k in npz.files)
            demos = [torch.from_numpy(npz[f"demo_{i}"]).to(DTYPE) for i in range(n)]
            rewards = torch.from_numpy(npz["rewards"]).to(DTYPE)
    except (OSError, KeyError, ValueError, EOFError) as err:
        raise RunDirectoryError(f"{path} cannot be read ({err}); the run directory is damaged") from None
    return demos, rewards
