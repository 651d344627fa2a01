"""A run's directory: the names of its files, its marker, its lock, and safe writes.

Rules every command follows:

* A run directory carries a marker file (``.torchlatent-run``) written when it is created. A
  non-empty directory without it is never written to (it may hold the user's own files).
* Every command that writes takes an exclusive lock (``fcntl.flock`` on ``.lock``); the lock is
  the kernel's, so it is released on any exit, a crash or SIGKILL included. A second writer gets
  :class:`RunDirectoryBusy` ("run directory ... in use by pid N").
* ``overwrite`` deletes only the files and folders a run writes (:attr:`RunDirectory.FILES`).
* Append-only JSON-lines files are fsync'd line by line; only a torn *last* line (a crash
  mid-write) is dropped; an undecodable line elsewhere is an error naming the file and line.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import time
import uuid
from pathlib import Path


class RunDirectoryError(ValueError):
    """A run directory cannot be used as asked; the message names it."""


class RunDirectoryBusy(RunDirectoryError):
    """Another process holds the run directory's lock."""


class RunDirectory:
    """The files of one run (or study) below ``path``.

    Example:
        >>> run = RunDirectory("runs/feeding")
        >>> run.create(overwrite=False)          # marker; refuses a directory of other files
        >>> with run.lock():
        ...     run.append_jsonl(run.rollouts, {"number": 0, "reward": -0.01})
    """

    MARKER = ".torchlatent-run"
    LOCK = ".lock"
    FILES = ("config.yaml", "study.json", "demos.npz", "method_state.pt", "rollouts.jsonl", "history.csv",
             "summary.json", "history.json", "model.pt", "demo_rewards.jsonl", "best.mp4", "best.png")
    FOLDERS = {"plots": ("learning_curve.png", "paths_3d.png", "latent.png"), "exchange": None}

    def __init__(self, path):
        self.path = Path(path)
        self._lock_file = None
        self._lock_depth = 0

    # ------------------------------------------------------------------ file names
    config = property(lambda self: self.path / "config.yaml")
    study = property(lambda self: self.path / "study.json")
    demos = property(lambda self: self.path / "demos.npz")
    method_state = property(lambda self: self.path / "method_state.pt")
    rollouts = property(lambda self: self.path / "rollouts.jsonl")
    history_csv = property(lambda self: self.path / "history.csv")
    summary = property(lambda self: self.path / "summary.json")
    history_json = property(lambda self: self.path / "history.json")
    model = property(lambda self: self.path / "model.pt")
    demo_rewards = property(lambda self: self.path / "demo_rewards.jsonl")
    plots = property(lambda self: self.path / "plots")
    exchange = property(lambda self: self.path / "exchange")

    @property
    def is_run(self) -> bool:
        """True when the directory was created as a run directory."""
        return (self.path / self.MARKER).is_file()

    @property
    def has_study(self) -> bool:
        """True when a study (method, demos, trials) has been written here."""
        return self.study.is_file()

    # ------------------------------------------------------------------ creation
    def check_usable(self) -> None:
        """Raise unless the directory is, or can become, a run directory (nothing is written)."""
        for parent in [self.path, *self.path.parents]:
            if parent.exists() and not parent.is_dir():
                what = "is a file" if parent == self.path else f"lies under the file {parent}"
                raise RunDirectoryError(f"output directory {self.path} {what}")
            if parent.exists():
                if not os.access(parent, os.W_OK | os.X_OK):
                    raise RunDirectoryError(f"output directory {self.path}: {parent} is not writable")
                break
        if self.path.is_dir() and not self.is_run and any(self.path.iterdir()):
            raise RunDirectoryError(f"output directory {self.path} holds files that are not a torchlatent run; "
                                    "choose an empty or new directory")

    def create(self, overwrite: bool = False) -> None:
        """Make the directory a run directory; with ``overwrite`` first delete an earlier run's files.

        Raises:
            RunDirectoryError: the path is a file, lies under one or is not writable; it holds
                files of the user's; or it holds a run and ``overwrite`` is False.
        """
        self.check_usable()
        if self.is_run and not overwrite:
            raise RunDirectoryError(f"output directory {self.path} already holds a run: pass --resume to continue "
                                    "it or --overwrite to replace it")
        self.path.mkdir(parents=True, exist_ok=True)
        if not self.is_run:
            self._write_marker()
        elif overwrite:
            with self.lock():
                self.delete_run_files()
                self._write_marker()  # a new run: a new id

    def _write_marker(self) -> None:
        (self.path / self.MARKER).write_text(f"torchlatent run directory\nid: {uuid.uuid4().hex[:12]}\n")

    @property
    def run_id(self) -> str:
        """The id of the run in the directory, new for every created or overwritten run."""
        for line in (self.path / self.MARKER).read_text().splitlines():
            if line.startswith("id: "):
                return line[4:].strip()
        raise RunDirectoryError(f"{self.path / self.MARKER} holds no run id")

    def delete_run_files(self) -> None:
        """Delete the files a run writes, and nothing else."""
        for name in self.FILES:
            (self.path / name).unlink(missing_ok=True)
        for folder, names in self.FOLDERS.items():
            folder = self.path / folder
            if names is None:
                shutil.rmtree(folder, ignore_errors=True)
            elif folder.is_dir():
                for name in names:
                    (folder / name).unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only if empty: the user's own figures stay

    # ------------------------------------------------------------------ lock
    @contextlib.contextmanager
    def lock(self, wait: float = 0.0):
        """Hold the directory's exclusive lock in the body (re-entrant within this object).

        Args:
            wait: seconds to wait for another holder to finish; 0 fails at once.

        Raises:
            RunDirectoryBusy: naming the pid of the holder.
        """
        if self._lock_depth == 0:
            self._acquire(wait)
        self._lock_depth += 1
        try:
            yield self
        finally:
            self._lock_depth -= 1
            if self._lock_depth == 0:
                fcntl.flock(self._lock_file, fcntl.LOCK_UN)
                self._lock_file.close()
                self._lock_file = None

    def _acquire(self, wait: float) -> None:
        if not self.is_run:
            raise RunDirectoryError(f"{self.path} is not a torchlatent run directory")
        handle = open(self.path / self.LOCK, "a+")
        deadline = time.monotonic() + wait
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    handle.seek(0)
                    holder = handle.read().strip() or "?"
                    handle.close()
                    raise RunDirectoryBusy(f"run directory {self.path} in use by pid {holder}") from None
                time.sleep(0.02)
        handle.seek(0)
        handle.truncate()
        handle.write(str(os.getpid()))
        handle.flush()
        self._lock_file = handle

    @property
    def locked(self) -> bool:
        """True while this object holds the lock."""
        return self._lock_depth > 0

    # ------------------------------------------------------------------ safe writes and reads
    @staticmethod
    def append_jsonl(path: Path, entry: dict) -> None:
        """Append one JSON line and force it to disk."""
        line = json.dumps(entry, allow_nan=False) + "\n"
        with open(path, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    @staticmethod
    def read_jsonl(path: Path, required: tuple[str, ...] = (), repair: bool = False) -> list[dict]:
        """Entries of a JSON-lines file; a torn last line is dropped (and cut off with ``repair``).

        Raises:
            RunDirectoryError: an undecodable line before the last one, or an entry without one
                of the ``required`` keys, naming the file and line.
        """
        if not path.exists():
            return []
        data = path.read_bytes()
        lines = data.split(b"\n")
        complete, tail = lines[:-1], lines[-1]  # a file that ends in "\n" has an empty tail
        entries = []
        for number, line in enumerate(complete, start=1):
            try:
                entry = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                if number == len(complete) and not tail:
                    entry = None  # a torn last line that still got its newline: dropped below
                else:
                    raise RunDirectoryError(f"{path} line {number} is not valid JSON; the file is left as it is "
                                            "(remove or fix that line)") from None
            if entry is None:
                tail = line
                break
            if not isinstance(entry, dict) or any(key not in entry for key in required):
                missing = [k for k in required if not isinstance(entry, dict) or k not in entry]
                raise RunDirectoryError(f"{path} line {number} lacks the keys {missing}")
            entries.append(entry)
        if tail and repair:
            keep = sum(len(line) + 1 for line in complete[: len(entries)])
            with open(path, "r+b") as f:
                f.truncate(keep)
                f.flush()
                os.fsync(f.fileno())
        return entries

    @staticmethod
    def write_atomic(path: Path, data: bytes) -> None:
        """Replace ``path`` by ``data`` all at once (write a temporary file, fsync, rename)."""
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        directory = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)

    @staticmethod
    def read_json(path: Path) -> dict:
        """A JSON file, or RunDirectoryError naming it when it is missing or truncated."""
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            raise RunDirectoryError(f"{path} is missing") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise RunDirectoryError(f"{path} is not valid JSON ({err}); the run directory is damaged") from None
