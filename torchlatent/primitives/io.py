"""Loading and saving demonstrations in the formats people record them in.

Supported (by file ending):

* ``.npy``: an (N, T, r) array.
* ``.npz``: key ``demos`` (N, T, r), or keys ``demo_0``, ``demo_1``, ... of shapes (T_n, r);
  optional timestamps ``times`` (N, T) or ``time_0``, ``time_1``, ...
* ``.csv``: one long table with a ``demo`` column (demo id; demos in order of first appearance),
  an optional ``time`` column and one column per DoF; or a directory of CSV files, one per demo
  (sorted by name), each with an optional ``time`` column and one column per DoF. CSV files are
  UTF-8 (a byte-order mark, as Excel writes, is skipped); column names must be unique.

Every demo is resampled to ``n_steps`` samples uniformly spaced in phase s = (t - t_0) /
(t_end - t_0) (by linear interpolation; without timestamps the samples are taken as uniform).
"""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np
import torch

from torchlatent._checks import DTYPE

DEMO_COLUMN = "demo"
TIME_COLUMN = "time"


def resample_to_phase(values: np.ndarray, times: np.ndarray | None, n_steps: int) -> np.ndarray:
    """Resample one demo (T, r) with timestamps (T,) (or None) to (n_steps, r) uniform in phase."""
    if times is None:
        phase = np.linspace(0.0, 1.0, values.shape[0])
    else:
        span = times[-1] - times[0]
        phase = (times - times[0]) / span
    grid = np.linspace(0.0, 1.0, n_steps)
    return np.stack([np.interp(grid, phase, values[:, j]) for j in range(values.shape[1])], axis=1)


def _check_demo(values: np.ndarray, times: np.ndarray | None, where: str) -> None:
    if values.ndim != 2:
        raise ValueError(f"{where}: a demo must be a (T, r) table, got shape {values.shape}")
    if values.shape[0] < 2:
        raise ValueError(f"{where}: a demo needs at least 2 samples, got {values.shape[0]}")
    if values.shape[1] == 0:
        raise ValueError(f"{where}: a demo needs at least one DoF column")
    if not np.isfinite(values).all():
        raise ValueError(f"{where}: contains NaN or inf")
    if times is not None:
        if times.shape != (values.shape[0],):
            raise ValueError(f"{where}: field '{TIME_COLUMN}' has {times.shape[0]} entries "
                             f"for {values.shape[0]} samples")
        if not np.isfinite(times).all() or not (np.diff(times) > 0).all():
            raise ValueError(f"{where}: field '{TIME_COLUMN}' must increase strictly and be finite")


def load_demonstrations(path, n_steps: int | None = None, min_demos: int = 2) -> torch.Tensor:
    """Read demonstrations from ``path`` and resample them to a common length.

    Args:
        path: a .npy, .npz or .csv file, or a directory of .csv files (see module docstring).
        n_steps: samples per demo after resampling; default the median demo length.
        min_demos: fewer demos than this is an error.

    Returns:
        (N, n_steps, r) float64 tensor.

    Raises:
        ValueError: naming the file (and field) for missing files, unknown formats, NaN, too few
            samples or demos, and demos whose DoF differ.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such file or directory")
    if path.is_dir():
        files = sorted(path.glob("*.csv"))
        if not files:
            raise ValueError(f"{path}: the directory holds no .csv files")
        demos = [_read_csv_demo(f) for f in files]
    elif path.suffix == ".npy":
        demos = _read_npy(path)
    elif path.suffix == ".npz":
        demos = _read_npz(path)
    elif path.suffix == ".csv":
        demos = _read_csv_table(path)
    else:
        raise ValueError(f"{path}: unknown demonstration format {path.suffix!r} (use .npy, .npz or .csv)")
    if len(demos) < min_demos:
        raise ValueError(f"{path}: holds {len(demos)} demos, at least {min_demos} are needed")
    n_dof = demos[0][0].shape[1]
    for where, (values, _) in zip(_labels(path, len(demos)), demos):
        if values.shape[1] != n_dof:
            raise ValueError(f"{where}: has {values.shape[1]} DoF, the first demo has {n_dof}")
    if n_steps is None:
        n_steps = int(np.median([values.shape[0] for values, _ in demos]))
    if n_steps < 2:
        raise ValueError(f"n_steps must be >= 2, got {n_steps}")
    resampled = [resample_to_phase(values, times, n_steps) for values, times in demos]
    return torch.from_numpy(np.stack(resampled)).to(DTYPE)


def _labels(path: Path, n: int) -> list[str]:
    if path.is_dir():
        return [str(f) for f in sorted(path.glob("*.csv"))]
    return [f"{path} demo {k}" for k in range(n)]


def _read_npy(path: Path) -> list[tuple[np.ndarray, None]]:
    try:
        array = np.load(path, allow_pickle=False)
    except (ValueError, EOFError, OSError) as err:
        raise ValueError(f"{path}: not a numeric array ({err or 'empty file'})") from None
    if array.ndim != 3:
        raise ValueError(f"{path}: must hold an (N, T, r) array, got shape {array.shape}")
    demos = [(np.asarray(d, dtype=float), None) for d in array]
    for k, (values, _) in enumerate(demos):
        _check_demo(values, None, f"{path} demo {k}")
    return demos


def _read_npz(path: Path) -> list[tuple[np.ndarray, np.ndarray | None]]:
    try:
        archive = np.load(path, allow_pickle=False)
    except (ValueError, EOFError, OSError) as err:
        raise ValueError(f"{path}: not an .npz archive ({err or 'empty file'})") from None
    with archive:
        keys = set(archive.files)
        if "demos" in keys:
            array = archive["demos"]
            if array.ndim != 3:
                raise ValueError(f"{path}: field 'demos' must be (N, T, r), got shape {array.shape}")
            values = list(array.astype(float))
            times = list(archive["times"].astype(float)) if "times" in keys else [None] * len(values)
            if len(times) != len(values):
                raise ValueError(f"{path}: field 'times' has {len(times)} rows for {len(values)} demos")
        else:
            n = sum(1 for k in keys if k.startswith("demo_"))
            if n == 0:
                raise ValueError(f"{path}: needs a field 'demos' or fields 'demo_0', 'demo_1', ...")
            missing = [f"demo_{k}" for k in range(n) if f"demo_{k}" not in keys]
            if missing:
                raise ValueError(f"{path}: field {missing[0]!r} is missing")
            values = [archive[f"demo_{k}"].astype(float) for k in range(n)]
            times = [archive[f"time_{k}"].astype(float) if f"time_{k}" in keys else None for k in range(n)]
    demos = list(zip(values, times))
    for k, (v, t) in enumerate(demos):
        _check_demo(v, t, f"{path} demo {k}")
    return demos


def _read_columns(path: Path) -> dict[str, list[str]]:
    """The columns (header name -> cells) of a UTF-8 CSV file; an Excel byte-order mark and blank
    lines are skipped."""
    try:
        with path.open(encoding="utf-8-sig", newline="") as f:
            reader = csv.reader(f)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise ValueError(f"{path}: the file is empty") from None
            columns: dict[str, list[str]] = {}
            for name in header:
                if name in columns:
                    raise ValueError(f"{path}: column {name!r} appears more than once in the header")
                columns[name] = []
            line = 1
            # Rows are moved into the columns in small chunks: no per-row lists stay alive.
            while chunk := list(itertools.islice(reader, 256)):
                if set(map(len, chunk)) != {len(header)}:
                    for i, row in enumerate(chunk):
                        if row and len(row) != len(header):
                            raise ValueError(f"{path}: line {line + i + 1} has {len(row)} fields, "
                                             f"the header has {len(header)}")
                    line += len(chunk)
                    chunk = [row for row in chunk if row]  # only blank lines are left to drop
                else:
                    line += len(chunk)
                for column, cells in zip(columns.values(), zip(*chunk)):
                    column.extend(cells)
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not UTF-8 text ({_decode_error(path)}); save the file as UTF-8") from None
    return columns


def _decode_error(path: Path) -> str:
    """Line and byte at which ``path`` stops being UTF-8 (the reader's error counts within its buffer)."""
    data = path.read_bytes()
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        return f"line {line}, byte {err.start}: {err.reason}"
    return "cannot be decoded"


def _as_float(path: Path, columns: dict[str, list[str]], name: str) -> np.ndarray:
    cells = columns[name]
    try:
        return np.fromiter(map(float, cells), dtype=float, count=len(cells))
    except ValueError as err:
        raise ValueError(f"{path}: column {name!r} holds a non-number ({err})") from None


def _table(path: Path, columns: dict[str, list[str]], skip: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray | None]:
    """The DoF columns (all but ``skip``) as an (n, r) array and the time column (or None)."""
    dofs = [name for name in columns if name not in skip]
    if not dofs:
        raise ValueError(f"{path}: no DoF columns besides {list(skip)}")
    values = np.stack([_as_float(path, columns, name) for name in dofs], axis=1)
    times = _as_float(path, columns, TIME_COLUMN) if TIME_COLUMN in columns else None
    for name, data in zip(dofs, values.T):
        if not np.isfinite(data).all():
            raise ValueError(f"{path}: column {name!r} contains NaN or inf")
    return values, times


def _read_csv_demo(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    values, times = _table(path, _read_columns(path), skip=(TIME_COLUMN,))
    _check_demo(values, times, str(path))
    return values, times


def _read_csv_table(path: Path) -> list[tuple[np.ndarray, np.ndarray | None]]:
    columns = _read_columns(path)
    if DEMO_COLUMN not in columns:
        raise ValueError(f"{path}: a single CSV needs a {DEMO_COLUMN!r} column (or give a directory of per-demo CSVs)")
    values, times = _table(path, columns, skip=(DEMO_COLUMN, TIME_COLUMN))
    ids = columns[DEMO_COLUMN]
    first_seen = dict.fromkeys(ids)  # demo ids in order of first appearance
    if not first_seen:
        return []
    for k, demo_id in enumerate(first_seen):
        first_seen[demo_id] = k
    codes = np.fromiter(map(first_seen.__getitem__, ids), dtype=np.int64, count=len(ids))
    order = np.argsort(codes, kind="stable")  # rows grouped by demo, in file order within each
    splits = np.cumsum(np.bincount(codes, minlength=len(first_seen)))[:-1]
    values = np.split(values[order], splits)
    times = [None] * len(first_seen) if times is None else np.split(times[order], splits)
    demos = list(zip(values, times))
    for demo_id, (v, t) in zip(first_seen, demos):
        _check_demo(v, t, f"{path} demo {demo_id!r}")
    return demos


def save_demonstrations(path, demos, times=None, dof_names: list[str] | None = None) -> None:
    """Write demos (N, T, r) (and optional timestamps (N, T)) as .npy, .npz or a long .csv table."""
    path = Path(path)
    demos = np.asarray(torch.as_tensor(demos, dtype=DTYPE))
    if demos.ndim != 3:
        raise ValueError(f"demos must be (N, T, r), got shape {demos.shape}")
    times = None if times is None else np.asarray(times, dtype=float)
    if path.suffix == ".npy":
        if times is not None:
            raise ValueError("times cannot be stored in a .npy file; use .npz or .csv")
        np.save(path, demos)
    elif path.suffix == ".npz":
        extra = {} if times is None else {"times": times}
        np.savez_compressed(path, demos=demos, **extra)
    elif path.suffix == ".csv":
        names = dof_names or [f"q{j}" for j in range(demos.shape[2])]
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow([DEMO_COLUMN] + ([TIME_COLUMN] if times is not None else []) + names)
            for n, demo in enumerate(demos):
                for t, row in enumerate(demo):
                    stamp = [repr(float(times[n, t]))] if times is not None else []
                    writer.writerow([n] + stamp + [repr(float(v)) for v in row])
    else:
        raise ValueError(f"{path}: unknown demonstration format {path.suffix!r} (use .npy, .npz or .csv)")
