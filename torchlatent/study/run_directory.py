"""A run's directory: the names of its files, its marker, its lock, and safe writes.

Rules every command follows:

* A run directory carries a marker file (``.torchlatent-run``) written when it is created. A
  non-empty directory without it is never written to (it may hold the user's own files).
* Every command that writes takes an exclusive lock (``fcntl.flock`` on ``.lock``); the lock is
  the kernel's, so it is released on any exit, a crash or SIGKILL included. A second writer gets
  :class:`RunDirectoryBusy` ("run directory ... in use by pid N").
* ``overwrite`` deletes only the files and folders a run writes (:attr:`RunDirectory.FILES`).
* Append-only JSON-lines files are fsync'd line by line; an append that fails is rolled back
  (the file cut to its length before it) before the error is raised. Only a torn tail (bytes
  after the last newline: a crash mid-write) is ever dropped; an undecodable line that ends in a
  newline, the last one included, is an error naming the file and line.
* Run files are opened with ``O_NOFOLLOW``: a symbolic link planted in place of one (``.lock``,
  ``rollouts.jsonl``, a ``.tmp`` file...) is refused instead of followed.
"""

from __future__ import annotations

import contextlib
import errno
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
    FILES = ("config.yaml", "study.json", "demos.npz", "method_state.pt", "pending.json", "rollouts.jsonl",
             "history.csv", "summary.json", "history.json", "model.pt", "demo_rewards.jsonl", "best.mp4", "best.png")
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
    pending = property(lambda self: self.path / "pending.json")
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

    def discard(self, run_id: str) -> None:
        """Remove the run ``run_id`` that this process has just begun here and could not finish
        (a failed ``torchlatent study``): the files a run writes, their temporary files, the lock
        and the marker; then the directory itself if nothing else is left in it. A directory that
        now holds another run (another id) is left alone.
        """
        try:
            if not self.is_run or self.run_id != run_id:
                return
        except RunDirectoryError:  # a marker without an id: not the run begun here
            return
        self.delete_run_files()
        for name in (*self.FILES, self.MARKER):
            (self.path / f"{name}.tmp").unlink(missing_ok=True)
        (self.path / self.LOCK).unlink(missing_ok=True)
        (self.path / self.MARKER).unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            self.path.rmdir()  # only if empty

    def _write_marker(self) -> None:
        self.write_atomic(self.path / self.MARKER, f"torchlatent run directory\nid: {uuid.uuid4().hex[:12]}\n".encode())

    @property
    def run_id(self) -> str:
        """The id of the run in the directory, new for every created or overwritten run."""
        for line in (read_bytes(self.path / self.MARKER) or b"").decode(errors="replace").splitlines():
            if line.startswith("id: "):
                return line[4:].strip()
        raise RunDirectoryError(f"{self.path / self.MARKER} holds no run id")

    def delete_run_files(self) -> None:
        """Delete the files a run writes, and nothing else (a symbolic link in place of one of its
        folders is removed, never followed)."""
        for name in self.FILES:
            (self.path / name).unlink(missing_ok=True)
        for folder, names in self.FOLDERS.items():
            folder = self.path / folder
            if folder.is_symlink():
                folder.unlink()
            elif names is None:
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
        handle = os.fdopen(_open(self.path / self.LOCK, os.O_RDWR | os.O_CREAT), "r+")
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
    def is_run_file(self, path) -> bool:
        """True when ``path`` names one of the files a run writes here (or its lock, marker, a
        temporary file of one, or a file of its folders): commands must not write there."""
        here = {Path(os.path.abspath(self.path)), Path(os.path.realpath(self.path))}
        for candidate in {Path(os.path.abspath(path)), Path(os.path.realpath(path))}:
            name = candidate.name[:-4] if candidate.name.endswith(".tmp") else candidate.name
            if candidate.parent in here and name in (*self.FILES, self.MARKER, self.LOCK, *self.FOLDERS):
                return True
            if candidate.parent.parent in here and candidate.parent.name in self.FOLDERS:
                return True
        return False

    def check_not_run_file(self, path, name: str) -> None:
        """Raise RunDirectoryError when ``path`` (the argument ``name``) is a file of this run."""
        if self.is_run_file(path):
            raise RunDirectoryError(f"{name} {path} is a file of the run in {self.path}; choose another path")

    @staticmethod
    def append_jsonl(path: Path, entry: dict | str) -> None:
        """Append one JSON line (an entry, or its line already serialised) and force it to disk.

        An append that fails (a full disk, a failed fsync) is rolled back: the file is cut to
        its previous length before the error is raised.

        Raises:
            RunDirectoryError: the file ends in a torn line (repair it first) or is a symlink.
        """
        line = (entry if isinstance(entry, str) else json.dumps(entry, allow_nan=False)) + "\n"
        RunDirectory.append_bytes(path, line.encode())

    @staticmethod
    def append_bytes(path: Path, data: bytes) -> None:
        """Append whole lines to ``path`` and fsync; rolled back (cut to the old length) if that fails."""
        fd = _open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT)
        try:
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":
                raise RunDirectoryError(f"{path} ends in a torn line; reopen the study to repair it")
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view):]
                os.fsync(fd)
            except BaseException:
                os.ftruncate(fd, size)
                with contextlib.suppress(OSError):
                    os.fsync(fd)
                raise
        finally:
            os.close(fd)

    @staticmethod
    def read_jsonl(path: Path, required: tuple[str, ...] = (), repair: bool = False) -> list[dict]:
        """Entries of a JSON-lines file; a torn tail (bytes after the last newline) is skipped,
        and cut off with ``repair`` (see :meth:`cut_torn_tail` for a check before the cut).

        Raises:
            RunDirectoryError: an undecodable line that ends in a newline, or an entry without one
                of the ``required`` keys, naming the file and line; a symlinked file.
        """
        entries, tail = RunDirectory.read_jsonl_tail(path, required)
        if tail and repair:
            RunDirectory.cut_torn_tail(path, tail)
        return entries

    @staticmethod
    def read_jsonl_tail(path: Path, required: tuple[str, ...] = ()) -> tuple[list[dict], int]:
        """The entries of a JSON-lines file and the length in bytes of its torn tail (0: none)."""
        data = read_bytes(path)
        if data is None:
            return [], 0
        lines = data.split(b"\n")
        complete, tail = lines[:-1], lines[-1]  # a file that ends in "\n" has an empty tail
        entries = []
        for number, line in enumerate(complete, start=1):
            try:
                entry = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
                raise RunDirectoryError(f"{path} line {number} is not valid JSON (or nested too deeply); the file "
                                        "is left as it is (remove or fix that line)") from None
            if not isinstance(entry, dict) or any(key not in entry for key in required):
                missing = [k for k in required if not isinstance(entry, dict) or k not in entry]
                raise RunDirectoryError(f"{path} line {number} lacks the keys {missing}")
            entries.append(entry)
        return entries, len(tail)

    @staticmethod
    def cut_torn_tail(path: Path, tail: int) -> None:
        """Cut the last ``tail`` bytes of ``path`` if they still follow its last newline."""
        fd = _open(path, os.O_RDWR)
        try:
            size = os.fstat(fd).st_size
            if tail <= 0 or tail > size:
                return
            keep = size - tail
            if (keep and os.pread(fd, 1, keep - 1) != b"\n") or b"\n" in os.pread(fd, tail, keep):
                raise RunDirectoryError(f"{path} changed while it was being repaired")
            os.ftruncate(fd, keep)
            os.fsync(fd)
        finally:
            os.close(fd)

    @staticmethod
    def write_atomic(path: Path, data: bytes) -> None:
        """Replace ``path`` by ``data`` all at once (write a temporary file, fsync, rename)."""
        tmp = path.with_name(path.name + ".tmp")
        fd = _open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        directory = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(directory)
        finally:
            os.close(directory)

    @staticmethod
    def read_json(path: Path) -> dict:
        """A JSON file, or RunDirectoryError naming it when it is missing or truncated."""
        data = read_bytes(path)
        if data is None:
            raise RunDirectoryError(f"{path} is missing")
        try:
            return json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise RunDirectoryError(f"{path} is not valid JSON ({err}); the run directory is damaged") from None


def _open(path: Path, flags: int) -> int:
    """``os.open`` that refuses a symbolic link (``O_NOFOLLOW``), naming the file."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise RunDirectoryError(f"{path} is a symbolic link; run files are never followed") from None
        raise


def read_bytes(path: Path, limit: int | None = None) -> bytes | None:
    """The bytes of a run file (None when it is missing; at most ``limit``); a symlink is refused."""
    try:
        fd = _open(path, os.O_RDONLY)
    except FileNotFoundError:
        return None
    with os.fdopen(fd, "rb") as f:
        return f.read(-1 if limit is None else limit)
