"""The torch-free half of a study on disk, for the commands a shell loop runs for every trial
(``torchlatent tell``, ``status``, ``trials``): what a trial's line in rollouts.jsonl holds,
what a tell refuses before its commit, and ``pending.json``.

``pending.json`` is written right after method_state.pt, every time the method's state is saved
(:meth:`~torchlatent.study.storage.RunDirectoryStorage.save_state`): the trials pending in that
state (number, phase, point, weights, commanded trajectory, context), the sha256 of
method_state.pt and the run id. It is trusted only while that sha256 matches method_state.pt
on disk and the run id the directory's marker; otherwise (a run directory of an earlier version,
a crash between the two writes) :func:`open_journal` gives None and the callers load the
:class:`~torchlatent.study.study.Study` instead.

:func:`tell` records a pending trial through it: under the run directory's lock, with the
Study's own checks (reward, info and its metrics, the executed trajectory, the line's
serialisation), it appends the trial's line to rollouts.jsonl (the one commit point, rolled
back if it fails) and then its history.csv row. method_state.pt is left as it is: the method
learns of the trial when the study is next loaded (the next ``ask``), whose catch-up replays the
lines its saved state has not seen, as after a crash between a commit and the state's save.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from torchlatent.study.records import MAX_REWARD, HistoryCSV, is_finite_number, sign_of
from torchlatent.study.run_directory import RunDirectory, RunDirectoryError, read_bytes

FORMAT = "torchlatent-study-1"  # study.json
PENDING_FORMAT = "torchlatent-pending-1"
LOCK_WAIT_S = 30.0  # how long an ask or tell waits for another process's lock
SPEC_KEYS = ("method", "seed", "n_seed", "budget", "metric_names", "goals", "labels", "created")  # what is read here
ENTRY_KEYS = ("rollout", "phase", "reward", "wall_time", "info", "point", "weights", "commanded", "executed")


# ---------------------------------------------------------------------- what a tell refuses
def check_reward_value(value, given=None) -> float:
    """``value`` (a Python number) as a float: finite, of magnitude at most ``MAX_REWARD``; else
    ValueError showing ``given`` (what the caller was given, default ``value``)."""
    given = value if given is None else given
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"reward must be a finite number, got {given!r} of type {type(given).__name__}")
    try:
        value = float(value)
    except OverflowError:
        raise ValueError(f"reward must be a finite number of magnitude at most {MAX_REWARD:g}, "
                         f"got {given!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"reward must be a finite number, got {given!r}")
    if abs(value) > MAX_REWARD:
        raise ValueError(f"reward must be a finite number of magnitude at most {MAX_REWARD:g} (rescale the "
                         f"rewards), got {given!r}")
    return value


def check_trial_number(number) -> int:
    """``number`` as an int >= 0, else ValueError."""
    if isinstance(number, bool) or not isinstance(number, int):
        raise ValueError(f"trial must be an integer >= 0, got {number!r}")
    if number < 0:
        raise ValueError(f"trial must be >= 0, got {number}")
    return number


def check_recordable(info: dict, metric_names) -> dict:
    """``info`` (JSON values only) if it can be recorded, else ValueError naming the key: a
    non-finite number anywhere, a metric that is not a finite number."""
    check_finite(info, "info")
    for name in metric_names:
        value = info.get(name)
        if value is not None and not is_finite_number(value):
            raise ValueError(f"info[{name!r}] is the metric {name}: it must be a finite number or absent, "
                             f"got {value!r}")
    return info


def check_finite(value, name: str) -> None:
    """ValueError naming the key of a non-finite (or float-overflowing) number in a JSON value."""
    if isinstance(value, dict):
        for key, item in value.items():
            check_finite(item, f"{name}[{key!r}]")
    elif isinstance(value, list | tuple):
        for k, item in enumerate(value):
            check_finite(item, f"{name}[{k}]")
    elif isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{name} is {value!r}: a non-finite number cannot be recorded")
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2 ** 1023:
        raise ValueError(f"{name} is too large to record as a number")


def check_executed_shape(shape: tuple, n_dof: int) -> None:
    """ValueError unless an executed trajectory of ``shape`` is (T >= 2, n_dof)."""
    if len(shape) != 2 or shape[1] != n_dof or shape[0] < 2:
        raise ValueError(f"executed must have shape (T >= 2, {n_dof}), got {tuple(shape)}")


# ---------------------------------------------------------------------- the lines of rollouts.jsonl
def make_entry(number: int, phase: str, reward: float, wall_time: float, state: str, info: dict, point: list,
               weights: list, commanded: list, executed: list, context: list | None = None) -> dict:
    """A finished trial's line of rollouts.jsonl (before ``json.dumps``)."""
    entry = {"rollout": number, "phase": phase, "reward": reward, "wall_time": wall_time, "state": state,
             "info": info, "point": point, "weights": weights, "commanded": commanded, "executed": executed}
    return entry if context is None else {**entry, "context": context}


def check_entry(entry: dict, where: str) -> str:
    """The state of a rollouts.jsonl entry, or RunDirectoryError naming ``where`` when its state,
    reward or info is malformed."""
    state = entry.get("state", "complete")
    if state not in ("complete", "failed"):
        raise RunDirectoryError(f"{where}: state must be 'complete' or 'failed', got {state!r}")
    if not is_finite_number(entry["reward"]) or not isinstance(entry["info"], dict):
        raise RunDirectoryError(f"{where}: the reward must be a finite number and info an object")
    return state


def history_csv(path: Path, spec: dict) -> HistoryCSV:
    """The writer of a study's history.csv, its columns from the study's spec."""
    return HistoryCSV(path, spec["labels"]["method"], spec["labels"]["seed"], tuple(spec["metric_names"]),
                      spec.get("context"))


def history_row(writer: HistoryCSV, number: int, phase: str, reward: float, info: dict, wall_time: float,
                state: str) -> list:
    """A finished trial's history.csv row."""
    metrics = {name: info.get(name) for name in writer.metric_names}
    error = info.get("error", "") if state == "failed" else ""
    return writer.row(number, phase, reward, metrics, wall_time, error, state)


# ---------------------------------------------------------------------- pending.json
def pending_trial(number: int, phase: str, point: list, weights: list, commanded: list,
                  context: list | None = None) -> dict:
    """A pending trial as pending.json holds it."""
    trial = {"rollout": number, "phase": phase, "point": point, "weights": weights, "commanded": commanded}
    return trial if context is None else {**trial, "context": context}


def write_pending(run: RunDirectory, state: bytes, n_finished: int, trials: list[dict]) -> None:
    """Replace pending.json: ``trials`` pending in the method state ``state`` (the bytes just
    written to method_state.pt), which counts ``n_finished`` trials."""
    record = {"format": PENDING_FORMAT, "run_id": run.run_id, "state_sha256": hashlib.sha256(state).hexdigest(),
              "n_finished": n_finished, "trials": trials}
    run.write_atomic(run.pending, json.dumps(record, allow_nan=False).encode())


@dataclass
class TrialRecord:
    """A trial as rollouts.jsonl and pending.json describe it (what ``status`` and ``trials`` show)."""

    number: int
    phase: str
    state: str = "pending"
    reward: float | None = None
    info: dict = field(default_factory=dict)
    wall_time: float | None = None


class StudyView:
    """What a study's readers see of its ``spec``, ``trials`` and ``sign``, shared by
    :class:`~torchlatent.study.study.Study` and the torch-free :class:`Journal`."""

    @property
    def best_trial(self):
        """The finished trial with the highest reward, or the lowest for ``direction="minimize"``
        (None before the first)."""
        done = [t for t in self.trials if t.state == "complete"]
        return max(done, key=lambda t: self.sign * t.reward) if done else None

    @property
    def n_finished(self) -> int:
        return len(self.trials)

    @property
    def n_trials(self) -> int | None:
        """All trials (seed trials included) after which ``ask`` refuses; None: no end."""
        return self.spec["budget"]

    @property
    def budget(self) -> int | None:
        """The same as :attr:`n_trials` (all trials), kept for existing code; study.json keeps it
        under this name."""
        return self.spec["budget"]


class Journal(StudyView):
    """A study read from its JSON files, without torch: the attributes of a
    :class:`~torchlatent.study.study.Study` that :mod:`torchlatent.study.export` and
    ``torchlatent status`` read (``spec``, ``trials``, ``pending``, ``best_trial``, ``n_finished``,
    ``budget``, ``direction``, ``sign``, ``data.rewards``). Built by :func:`open_journal`."""

    def __init__(self, run: RunDirectory, spec: dict, entries: list[dict], waiting: dict[int, dict], tail: int):
        self.run, self.spec, self.entries, self.waiting, self.tail = run, spec, entries, waiting, tail
        self.trials = [TrialRecord(int(e["rollout"]), str(e["phase"]), e.get("state", "complete"), float(e["reward"]),
                                   e["info"], e["wall_time"]) for e in entries]

    @property
    def pending(self) -> list[TrialRecord]:
        return [TrialRecord(n, str(self.waiting[n]["phase"])) for n in sorted(self.waiting)]

    @property
    def direction(self) -> str:
        """``"maximize"`` or ``"minimize"`` (studies of earlier versions maximise)."""
        return self.spec.get("direction", "maximize")

    @property
    def sign(self) -> float:
        return sign_of(self.direction)

    @property
    def data(self) -> SimpleNamespace:
        """The demonstrations' rewards (``data.rewards``, a numpy array), read on first use."""
        return SimpleNamespace(rewards=demo_rewards(self.run))


def demo_rewards(run: RunDirectory):
    """The demonstrations' rewards (N,) from demos.npz, as float64 numpy; RunDirectoryError when
    the file is missing or damaged."""
    import numpy as np

    data = read_bytes(run.demos)
    if data is None:
        raise RunDirectoryError(f"{run.demos} is missing; the run directory is damaged")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return npz["rewards"].astype(np.float64)
    except (OSError, KeyError, ValueError, EOFError) as err:
        raise RunDirectoryError(f"{run.demos} cannot be read ({err}); the run directory is damaged") from None


def open_journal(path) -> Journal | None:
    """The study in ``path`` read from study.json, pending.json and rollouts.jsonl (in that
    order after pending.json: the state's file before the trials, as every reader), or None when
    they cannot be trusted or do not fit together (no study, no or a stale pending.json, a
    damaged line): the caller then loads the Study, which reports what is wrong.
    """
    run = path if isinstance(path, RunDirectory) else RunDirectory(path)
    try:
        if not (run.is_run and run.has_study):
            return None
        spec, record = run.read_json(run.study), read_bytes(run.pending)
        record = None if record is None else json.loads(record)
        if (not isinstance(spec, dict) or spec.get("format") != FORMAT or any(k not in spec for k in SPEC_KEYS)
                or not isinstance(spec["labels"], dict)
                or not isinstance(record, dict) or record.get("format") != PENDING_FORMAT
                or record.get("run_id") != run.run_id):
            return None
        state = read_bytes(run.method_state)
        if state is None or hashlib.sha256(state).hexdigest() != record["state_sha256"]:
            return None
        entries, tail = run.read_jsonl_tail(run.rollouts, ENTRY_KEYS)
        n_finished, pending = record["n_finished"], {int(t["rollout"]): t for t in record["trials"]}
        if not isinstance(n_finished, int) or n_finished > len(entries):
            return None
        for k, entry in enumerate(entries):
            check_entry(entry, f"{run.rollouts} line {k + 1}")
            if k >= n_finished:  # told since the state was saved: it must be one of its pending trials
                trial = pending.get(entry["rollout"])
                if trial is None or trial["weights"] != entry["weights"]:
                    return None
        told = {entry["rollout"] for entry in entries}
        waiting = {n: t for n, t in pending.items() if n not in told}
    except (RunDirectoryError, KeyError, TypeError, ValueError, AttributeError):
        return None
    return Journal(run, spec, entries, waiting, tail)


# ---------------------------------------------------------------------- a tell without torch
def tell(path, number, reward: float | None = None, info: dict | None = None, executed=None,
         error: str | None = None) -> tuple[dict, int] | None:
    """Record the reward of pending trial ``number`` (or, with ``error``, that it failed) in the
    study in ``path`` through pending.json, as :meth:`Study.tell` / :meth:`Study.fail` would
    record it: returns the committed entry and the number of finished trials, or None (nothing
    written) when the study must be loaded instead (see :func:`open_journal`; a torn last line
    to repair first).

    Args:
        info: JSON values (as ``json.loads`` gives them), checked as :meth:`Study.check_info` does.
        executed: a callable ``executed(spec, n_rows, n_dof) -> rows`` reading the executed
            trajectory (T, r) as lists of floats, given study.json and the rows and DoF the trial
            was asked with; None: the commanded trajectory.

    Raises:
        ValueError: as :meth:`Study.tell` (an unknown or finished trial, a bad reward, info or
            executed trajectory); nothing is written. RunDirectoryBusy: the lock was held for
            ``LOCK_WAIT_S``. OSError: the append failed (and was rolled back).
    """
    number = check_trial_number(number)
    run = path if isinstance(path, RunDirectory) else RunDirectory(path)
    if not run.is_run:
        return None
    with run.lock(LOCK_WAIT_S):
        journal = open_journal(run)
        if journal is None or journal.tail:
            return None
        spec, failed = journal.spec, error is not None
        info = {"failed": True, "error": str(error)} if failed else dict(info or {})
        reward = None if failed else check_reward_value(reward)
        check_recordable(info, spec["metric_names"])
        trial = journal.waiting.get(number)
        if trial is None:
            done = any(t.number == number for t in journal.trials)
            raise ValueError(f"trial {number} is {'already finished' if done else 'unknown (never asked)'}")
        commanded = trial["commanded"]
        rows = commanded if executed is None else executed(spec, len(commanded), len(commanded[0]))
        check_executed_shape((len(rows), len(rows[0]) if rows else 0), len(commanded[0]))
        if failed:  # the worst so far, in the study's direction (a cost: the highest)
            sign = sign_of(spec.get("direction", "maximize"))
            so_far = [float(r) for r in demo_rewards(run)] + [t.reward for t in journal.trials]
            reward = sign * min(sign * r for r in so_far)
        entry = make_entry(number, trial["phase"], reward, time.time() - spec["created"],
                           "failed" if failed else "complete", info, trial["point"], trial["weights"], commanded,
                           rows, trial.get("context"))
        try:
            line = json.dumps(entry, allow_nan=False)
        except (TypeError, ValueError) as err:  # info of a Python caller that is not JSON
            raise ValueError(f"trial {number} cannot be recorded: info must hold JSON values only ({err})") from None
        run.append_jsonl(run.rollouts, line)  # the commit point
        try:
            writer = history_csv(run.history_csv, spec)
            writer.append_row(history_row(writer, number, entry["phase"], reward, info, entry["wall_time"],
                                          entry["state"]))
        except (OSError, ValueError) as err:
            warnings.warn(f"trial {number} is recorded, but writing what follows from it failed "
                          f"({type(err).__name__}: {err}); history.csv is rebuilt from rollouts.jsonl next time",
                          RuntimeWarning, stacklevel=2)
    return entry, journal.n_finished + 1
