"""Where a :class:`torchlatent.study.study.Study` keeps its trials: in memory or in a run directory.

Both storages implement one small interface, the Study's only way to its files:

* ``session()``: exclusive access for one ask or tell; yields True when another process changed
  the study since this one last read or wrote it (the Study then catches up).
* ``hold()``: keep that access over many sessions (a driver's whole loop); re-entrant.
* ``create(spec, demos, demo_rewards, demo_metrics, state)``, ``read()``: write a new study;
  read back its method state and trial entries. ``state`` is always a function giving the
  method's state dict, called only by a storage that writes it.
* ``commit(line)``: append one finished trial's serialised entry: the commit point. It is
  rolled back if it fails, so it either happened (on disk, fsync'd) or did not.
* ``record(row, state)``: what follows a commit and is derived from the trials (a history.csv
  row, the method's state); ``save_state(state)`` after an ask; ``repair(rows)`` rebuilds
  history.csv from the trials.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import torch

from torchlatent.study.journal import ENTRY_KEYS, LOCK_WAIT_S, history_csv, history_row, write_pending
from torchlatent.study.records import HistoryCSV
from torchlatent.study.run_directory import RunDirectory, RunDirectoryError, read_bytes


class InMemoryStorage:
    """A study kept in this process only: nothing else can change it."""

    path = None
    holds_study = False

    def __init__(self):
        self.lines: list[str] = []
        self.state = None  # the study's state function: read() calls it

    def prepare(self, overwrite: bool) -> None:
        """Nothing to make ready."""

    def read_study(self, format: str, keys: tuple[str, ...]):
        raise ValueError("a study kept in memory cannot be reopened; give it a directory")

    @contextlib.contextmanager
    def hold(self):
        yield self

    @contextlib.contextmanager
    def session(self):
        yield False

    def attach(self, spec: dict, n_demo: int) -> None:
        """Nothing to set up."""

    def create(self, spec: dict, demos: dict, demo_rewards: list, demo_metrics: list, state) -> None:
        self.state = state

    def read(self, repair: bool = False) -> tuple[dict, list[dict]]:
        return self.state(), [json.loads(line) for line in self.lines]

    def commit(self, line: str) -> None:
        self.lines.append(line)

    def record(self, trial, state) -> None:
        """Nothing derived to write."""

    def save_state(self, state) -> None:
        """The state is the live method's."""

    def repair(self, trials: list) -> None:
        """Nothing derived to rebuild."""

    def read_spec(self) -> None:
        """No spec but the live study's."""

    def write_spec(self, spec: dict) -> None:
        """The live study's spec is the only one."""


class RunDirectoryStorage:
    """A study in a :class:`RunDirectory`: study.json, demos.npz, rollouts.jsonl (the trials,
    append-only: the source of truth), method_state.pt, pending.json (its pending trials, for a
    tell without torch: :mod:`torchlatent.study.journal`) and history.csv (derived).

    Every session takes the directory's lock (waiting up to ``LOCK_WAIT_S``) and checks that the
    directory still holds the run this storage opened (its run id): a directory re-created by
    another process (``overwrite``) is refused rather than written into. A session reports a
    change when method_state.pt or rollouts.jsonl changed since this storage last read or wrote
    them (a trial told through pending.json changes only rollouts.jsonl).
    """

    def __init__(self, run: RunDirectory):
        self.run = run
        self.csv: HistoryCSV | None = None
        self.run_id: str | None = None
        self._seen = None  # (inode, mtime, size) of method_state.pt and rollouts.jsonl as last read or written
        self._holds: list[contextlib.ExitStack] = []  # of hold() bodies still waiting for the lock

    @property
    def path(self) -> Path:
        return self.run.path

    @property
    def holds_study(self) -> bool:
        return self.run.has_study

    def prepare(self, overwrite: bool) -> None:
        """Make the directory a run directory (with ``overwrite``, first delete an earlier run)."""
        if overwrite or not self.run.is_run:
            self.run.create(overwrite=overwrite)

    def read_study(self, format: str, keys: tuple[str, ...]) -> tuple[dict, tuple[list[torch.Tensor], torch.Tensor]]:
        """study.json (checked for its ``format`` and ``keys``) and the demos and their rewards."""
        run = self.run
        if not run.has_study:
            raise RunDirectoryError(f"{run.path} holds no study (study.json is missing)")
        spec = run.read_json(run.study)
        if not isinstance(spec, dict) or spec.get("format") != format:
            raise RunDirectoryError(f"{run.study} is not a torchlatent study of format {format}")
        missing = [k for k in keys if k not in spec]
        if missing or not isinstance(spec["options"], dict) or not isinstance(spec["labels"], dict):
            raise RunDirectoryError(f"{run.study} lacks the keys {missing} or holds malformed ones; "
                                    "the run directory is damaged")
        return spec, _read_demos(run.demos)

    def attach(self, spec: dict, n_demo: int) -> None:
        """Take the study's history.csv columns from its spec (and its number of demos)."""
        self.n_demo = n_demo
        self.csv = history_csv(self.run.history_csv, spec)

    # ------------------------------------------------------------------ access
    @contextlib.contextmanager
    def hold(self):
        """Hold the lock until the body ends (taken once the directory is a run directory)."""
        with contextlib.ExitStack() as stack:
            if self.run.is_run:
                stack.enter_context(self.run.lock())
            else:
                self._holds.append(stack)  # create() takes the lock for it
            try:
                yield self
            finally:
                if stack in self._holds:
                    self._holds.remove(stack)

    @contextlib.contextmanager
    def session(self):
        with self.run.lock(LOCK_WAIT_S):
            self._check_run_id()
            yield self._stamps() != self._seen

    def _check_run_id(self) -> None:
        current = self.run.run_id
        if self.run_id is None:
            self.run_id = current
        elif current != self.run_id:
            raise RunDirectoryError(f"{self.run.path} now holds another run (id {current}, this study opened "
                                    f"{self.run_id}): it was re-created; nothing was written")

    # ------------------------------------------------------------------ files
    def create(self, spec: dict, demos: dict, demo_rewards: list, demo_metrics: list, state) -> None:
        run = self.run
        self.attach(spec, len(demo_rewards))
        while self._holds:  # a hold() begun before the directory was a run holds it from now on
            self._holds.pop().enter_context(run.lock())
        with run.lock():
            if run.has_study:
                raise RunDirectoryError(f"{run.path} already holds a study")
            self.run_id = run.run_id
            buffer = io.BytesIO()
            np.savez(buffer, **demos)
            run.write_atomic(run.demos, buffer.getvalue())
            run.write_atomic(run.rollouts, b"")
            self.csv.start(demo_rewards, demo_metrics)
            self.save_state(state)
            run.write_atomic(run.study, json.dumps(spec, indent=1).encode())  # last: the study now exists

    def read(self, repair: bool = False) -> tuple[dict, list[dict]]:
        """The method's saved state and the trials' entries.

        The state is read first: a writer appends a trial before it saves the state after it, so
        a reader never sees a state ahead of the trials it reads next. With ``repair`` a torn
        tail of rollouts.jsonl is cut, once the state shows it is not a confirmed trial.
        """
        run = self.run
        if self.run_id is None and run.is_run:
            self.run_id = run.run_id
        state = check_state(_load_state(run.method_state), run.method_state)
        entries, tail = run.read_jsonl_tail(run.rollouts, ENTRY_KEYS)
        if state["n_finished"] > len(entries):
            raise RunDirectoryError(f"{run.rollouts} holds {len(entries)} trials but the method was told "
                                    f"{state['n_finished']}: the file was cut; the study cannot be resumed")
        if tail and repair:
            run.cut_torn_tail(run.rollouts, tail)
        self._seen = self._stamps()
        return state, entries

    def commit(self, line: str) -> None:
        self.run.append_jsonl(self.run.rollouts, line)
        self._seen = self._stamps()

    def record(self, trial, state) -> None:
        self.csv.append_row(self._row(trial))
        self.save_state(state)

    def save_state(self, state) -> None:
        """Replace method_state.pt, then pending.json (the state's pending trials, if it has them)."""
        state = state()
        pending = state.pop("pending_trials", None)
        buffer = io.BytesIO()
        torch.save(state, buffer)
        self.run.write_atomic(self.run.method_state, buffer.getvalue())
        if pending is not None:
            write_pending(self.run, buffer.getvalue(), state["n_finished"], pending)
        self._seen = self._stamps()

    def repair(self, trials: list) -> None:
        """Rewrite history.csv from the trials unless it holds exactly their rows already (after
        its header and demo rows, which are kept)."""
        path = self.run.history_csv
        text = (read_bytes(path) or b"").decode(errors="replace")
        buffer = io.StringIO()
        csv.writer(buffer).writerows([self._row(t) for t in trials])
        wanted = "".join(text.splitlines(keepends=True)[: 1 + self.n_demo]) + buffer.getvalue()
        if text != wanted:
            self.run.write_atomic(path, wanted.encode())

    def read_spec(self) -> dict:
        """study.json as it is on disk now (another process may have extended the budget)."""
        return self.run.read_json(self.run.study)

    def write_spec(self, spec: dict) -> None:
        """Replace study.json atomically."""
        self.run.write_atomic(self.run.study, json.dumps(spec, indent=1).encode())

    def _row(self, trial) -> list:
        return history_row(self.csv, trial.number, trial.phase, trial.reward, trial.info, trial.wall_time, trial.state)

    def _stamps(self) -> tuple:
        return _stamp(self.run.method_state), _stamp(self.run.rollouts)


def open_storage(directory) -> InMemoryStorage | RunDirectoryStorage:
    """The storage of ``directory``: None keeps the study in memory; a path or a
    :class:`RunDirectory` keeps it there."""
    if directory is None:
        return InMemoryStorage()
    if isinstance(directory, (InMemoryStorage, RunDirectoryStorage)):
        return directory
    return RunDirectoryStorage(directory if isinstance(directory, RunDirectory) else RunDirectory(directory))


def _read_demos(path: Path) -> tuple[list[torch.Tensor], torch.Tensor]:
    data = read_bytes(path)
    if data is None:
        raise RunDirectoryError(f"{path} is missing; the run directory is damaged")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            n = sum(k.startswith("demo_") for k in npz.files)
            demos = [torch.from_numpy(npz[f"demo_{i}"]).to(torch.float64) for i in range(n)]
            rewards = torch.from_numpy(npz["rewards"]).to(torch.float64)
    except (OSError, KeyError, ValueError, EOFError) as err:
        raise RunDirectoryError(f"{path} cannot be read ({err}); the run directory is damaged") from None
    return demos, rewards


def _load_state(path: Path):
    data = read_bytes(path)
    if data is None:
        raise RunDirectoryError(f"{path} is missing; the study cannot be reopened")
    try:
        return torch.load(io.BytesIO(data), weights_only=True)
    except Exception as err:  # a damaged or foreign file: refused without running anything in it
        raise RunDirectoryError(f"{path} cannot be read ({type(err).__name__}); the run directory is damaged") from None


def check_state(state, path) -> dict:
    """``state`` if it is a method state file's content (``n_finished``, ``method``), else
    RunDirectoryError naming ``path``."""
    if (not isinstance(state, dict) or not isinstance(state.get("method"), dict)
            or isinstance(state.get("n_finished"), bool) or not isinstance(state.get("n_finished"), int)
            or state["n_finished"] < 0):
        raise RunDirectoryError(f"{path} is not a method state (a dict with n_finished >= 0 and method); "
                                "the run directory is damaged")
    return state


def _stamp(path: Path):
    try:
        st = path.lstat()
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_mtime_ns, st.st_size
