"""Running the loop by hand on a real robot: write each trajectory, read back its reward."""

from __future__ import annotations

import csv
import io
import math
import os
import sys
import time
import uuid
import warnings
from collections.abc import Callable
from pathlib import Path

import torch

from torchlatent._checks import DTYPE, as_tensor
from torchlatent.objects import import_object
from torchlatent.tasks.base import Rollout, StopRun

EXCHANGE_DIR = "exchange"
SETTLE_SECONDS = 1.0  # a reward file without a final newline is taken once unchanged this long
MAX_REWARD_FILE = 4096  # bytes of a reward file read (two short lines)
MAX_TRAJECTORY_FILE = 64 * 2**20  # bytes of a trajectory CSV read


class InteractiveTask:
    """A task whose executor is a person (or a script) next to the robot.

    Rollout N of the run (numbered from 0; a resumed run goes on from its finished rollouts)
    writes, each complete before it appears (written to a ``.tmp`` file, then renamed):

    1. ``rollout_NNN.request``: one line, the request id ``"{run_id}:{N}"``;
    2. ``rollout_NNN.csv``: the commanded trajectory (columns ``phase`` and one per DoF).

    It then waits for the measured reward: typed at the prompt, or, with
    ``wait_for_files=True``, read from ``rollout_NNN.reward``, which the robot side writes as two
    lines, the request id and the reward, to ``rollout_NNN.reward.tmp`` and then renames::

        printf '%s\\n%s\\n' "$(cat rollout_007.request)" -0.0123 > rollout_007.reward.tmp
        mv rollout_007.reward.tmp rollout_007.reward

    A reward file that carries another request id (left by an earlier run, or for another
    rollout) is ignored with a warning, and one that is empty or incomplete (a complete file has
    both lines and ends with a newline, or stays unchanged for a second) is waited on. A reward
    that is not a finite number fails the rollout. If a ``rollout_NNN.executed.csv`` (same
    columns; write it before the reward) newer than the request is there, it is taken as the
    executed trajectory; otherwise the commanded one is. The rollout's info holds the trajectory
    file and the request id (``{"file": ..., "request": ...}``).

    Args:
        directory: where the exchange files go. Default: ``RUN_DIR/exchange`` when the runner
            attaches a run (:meth:`attach_run`), else ``rollouts`` in the working directory.
        reward: reward of recorded trajectories (the demonstrations): a callable
            (T, r) -> float or its "module:function" name; if None, it is asked for as well.
        dof_names: column names of the trajectory files (default q0, q1, ...).
        wait_for_files: read rewards from files instead of the prompt.
        poll_seconds: how often to look for a reward file.
        input_fn, output: the prompt's input function (default ``input``) and output stream
            (default ``sys.stdout``).
    """

    def __init__(self, directory=None, reward: Callable | str | None = None, dof_names=None,
                 wait_for_files: bool = False, poll_seconds: float = 0.5, input_fn=None, output=None):
        self.directory_given = directory is not None
        self.directory = Path(directory) if self.directory_given else Path("rollouts")
        if self.directory_given:
            self.directory.mkdir(parents=True, exist_ok=True)
        self.reward_fn = import_object(reward, "reward") if isinstance(reward, str) else reward
        self.dof_names = list(dof_names) if dof_names else None
        self.wait_for_files, self.poll_seconds = wait_for_files, float(poll_seconds)
        self.input_fn = input_fn or (lambda prompt: input(prompt))  # looked up when asked
        self.output = output or sys.stdout
        self.run_id = uuid.uuid4().hex[:12]  # a fresh id per task unless a run is attached
        self.n_rollouts = 0
        self.n_demos = 0
        self._warned: set[tuple[str, str]] = set()

    def attach_run(self, directory, run_id: str, first_rollout: int = 0) -> None:
        """Take part in the run in ``directory`` (called by the runner before the first rollout).

        Args:
            directory: the run directory; the exchange files go to ``directory/exchange``
                unless the task was given its own ``directory``.
            run_id: the run's id, the first part of every request id; keep it when the run is
                resumed (an answer to a request of the interrupted process is still taken) and
                use a new one for a new run (answers left by another run are then ignored).
            first_rollout: number of the next rollout: the number of rollouts the run has
                finished (0 for a new run).
        """
        if not isinstance(run_id, str) or not run_id or run_id != run_id.strip() or any(c in run_id for c in "\r\n"):
            raise ValueError(f"run_id must be a non-empty one-line string without outer spaces, got {run_id!r}")
        if isinstance(first_rollout, bool) or not isinstance(first_rollout, int) or first_rollout < 0:
            raise ValueError(f"first_rollout must be an integer >= 0, got {first_rollout!r}")
        if not self.directory_given:
            self.directory = Path(directory) / EXCHANGE_DIR
        self.run_id, self.n_rollouts = run_id, first_rollout

    def _names(self, n_dof: int) -> list[str]:
        names = self.dof_names or [f"q{j}" for j in range(n_dof)]
        if len(names) != n_dof:
            raise ValueError(f"dof_names has {len(names)} names for a trajectory with {n_dof} DoF")
        return names

    def _ask(self, question: str) -> float:
        while True:
            print(question, file=self.output, flush=True)
            try:
                answer = self.input_fn("reward> ")
            except EOFError:
                raise StopRun("no reward was given (input closed); continue with --resume") from None
            try:
                value = float(answer)
            except ValueError:
                value = math.nan
            if math.isfinite(value):
                return value
            print(f"not a finite number: {answer!r}", file=self.output, flush=True)

    def _warn_once(self, path: Path, text: str, message: str) -> None:
        if (str(path), text) not in self._warned:
            self._warned.add((str(path), text))
            warnings.warn(message, RuntimeWarning, stacklevel=3)

    def on_replay(self, trajectory, rollout) -> None:
        """A driver serves a recorded rollout instead of executing it: keep the numbering in step."""
        self.n_rollouts += 1

    def reward(self, trajectory) -> float:
        """Reward of a recorded trajectory: ``reward`` if given, else asked for."""
        path = as_tensor(trajectory, "trajectory", ndim=2)
        if self.reward_fn is not None:
            return float(self.reward_fn(path))
        self.n_demos += 1
        return self._ask(f"reward of demonstration {self.n_demos - 1}?")

    def rollout(self, trajectory) -> Rollout:
        """Write the request and the trajectory, wait for its execution's reward."""
        number = self.n_rollouts
        self.n_rollouts += 1  # also when this rollout fails: a replay counts it too
        path = as_tensor(trajectory, "trajectory", ndim=2)
        names = self._names(path.shape[1])
        request_id = f"{self.run_id}:{number}"
        self.directory.mkdir(parents=True, exist_ok=True)
        stem = self.directory / f"rollout_{number:03d}"
        request_file, trajectory_file = stem.with_suffix(".request"), stem.with_suffix(".csv")
        table = io.StringIO()
        write_trajectory(table, path, names)
        _write_if_changed(request_file, request_id + "\n")  # first: a robot seeing the .csv reads its id
        _write_if_changed(trajectory_file, table.getvalue())
        if self.wait_for_files:
            print(f"execute {trajectory_file} (request {request_id}); waiting for {stem}.reward",
                  file=self.output, flush=True)
            reward = self._wait_for_reward(stem.with_suffix(".reward"), request_id)
        else:
            reward = self._ask(f"execute {trajectory_file} on the robot, then enter the measured reward")
        executed_file = Path(f"{stem}.executed.csv")
        executed = path
        info = {"file": str(trajectory_file), "request": request_id}
        if executed_file.exists():
            if executed_file.stat().st_mtime_ns >= request_file.stat().st_mtime_ns:
                try:
                    executed = read_trajectory(executed_file, names)
                except (ValueError, OSError) as err:  # the reward stands; the commanded motion is recorded
                    warnings.warn(f"{err}; the commanded trajectory is recorded as executed", RuntimeWarning,
                                  stacklevel=2)
                    info["executed_error"] = str(err)
            else:
                self._warn_once(executed_file, str(executed_file.stat().st_mtime_ns),
                                f"{executed_file} is older than request {request_id}: ignored as stale "
                                "(the commanded trajectory is recorded as executed)")
        return Rollout(executed, reward, info)

    def _wait_for_reward(self, reward_file: Path, request_id: str) -> float:
        previous, since = None, time.monotonic()
        while True:
            try:
                with reward_file.open("rb") as f:
                    text = f.read(MAX_REWARD_FILE).decode("utf-8-sig", errors="replace")
            except FileNotFoundError:
                text = None
            except OSError as err:  # a directory, a file without read permission: waited on
                self._warn_once(reward_file, type(err).__name__, f"{reward_file} cannot be read ({err}); waiting")
                text = None
            if text != previous:
                previous, since = text, time.monotonic()
            settled = time.monotonic() - since >= SETTLE_SECONDS
            reward = self._answer(reward_file, request_id, text, settled)
            if reward is not None:
                return reward
            time.sleep(self.poll_seconds)

    def _answer(self, reward_file: Path, request_id: str, text: str | None, settled: bool) -> float | None:
        """The reward in ``text`` if it answers ``request_id`` and is complete, else None (wait)."""
        if text is None or not text.strip():
            return None
        complete = text.endswith("\n") or settled
        lines = [line.strip() for line in text.strip().splitlines()]
        if lines[0] != request_id:
            if len(lines) > 1 or complete:
                self._warn_once(reward_file, text, f"{reward_file} answers request {lines[0]!r}, not {request_id!r}: "
                                "ignored as stale (its first line must be the id in the .request file); waiting")
            return None
        if len(lines) < 2 or not complete:
            return None
        try:
            value = float(lines[1])
        except ValueError:
            self._warn_once(reward_file, text, f"{reward_file}: the reward {lines[1]!r} is not a number; "
                            "waiting for a corrected file")
            return None
        if not math.isfinite(value):
            raise ValueError(f"{reward_file}: the reward {lines[1]!r} is not a finite number")
        return value


def _write_if_changed(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename, unless it holds it already
    (a resumed run keeps its files, and their times, as they were)."""
    try:
        if path.read_text() == text:
            return
    except (FileNotFoundError, UnicodeDecodeError):
        pass
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        f.write(text)
    os.replace(tmp, path)


def write_trajectory(destination, trajectory: torch.Tensor, names: list[str]) -> None:
    """(T, r) trajectory as CSV with a ``phase`` column in [0, 1], to a file path or a text stream."""
    if not hasattr(destination, "write"):
        with Path(destination).open("w", newline="") as f:
            write_trajectory(f, trajectory, names)
        return
    phase = torch.linspace(0.0, 1.0, trajectory.shape[0], dtype=DTYPE)
    writer = csv.writer(destination, lineterminator="\n")
    writer.writerow(["phase", *names])
    for s, row in zip(phase.tolist(), trajectory.tolist()):
        writer.writerow([f"{s:.6f}", *(repr(v) for v in row)])


def read_trajectory(path: Path, names: list[str]) -> torch.Tensor:
    """The DoF columns ``names`` of a trajectory CSV (at most ``MAX_TRAJECTORY_FILE`` bytes): (T, r).

    Raises:
        ValueError: naming the file (and the row): missing columns, a short row, a cell that is
            not a finite number, a file too large.
    """
    with Path(path).open("rb") as f:
        data = f.read(MAX_TRAJECTORY_FILE + 1)
    if len(data) > MAX_TRAJECTORY_FILE:
        raise ValueError(f"{path}: larger than {MAX_TRAJECTORY_FILE} bytes; not a trajectory file")
    rows = list(csv.DictReader(io.StringIO(data.decode("utf-8-sig", errors="replace"), newline="")))
    missing = [n for n in names if rows and n not in rows[0]]
    if not rows or missing:
        raise ValueError(f"{path}: needs columns {names}")
    values = []
    for k, row in enumerate(rows, start=2):
        try:
            values.append([float(row[n]) for n in names])
            if not all(map(math.isfinite, values[-1])):
                raise ValueError
        except (TypeError, ValueError):
            raise ValueError(f"{path} line {k}: every column {names} needs a finite number") from None
    return as_tensor(values, str(path), ndim=2)
