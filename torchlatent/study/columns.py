"""The columns of the trajectory files a study hands out and takes back (``ask --out``, ``tell
--executed``, ``best --out``): the demonstrations' own DoF names and, when the demos were
timed, a ``time`` column in seconds over their mean duration; otherwise ``q0..`` and a
``phase`` column in [0, 1].

The names and duration are stored in study.json (``"columns": {"names": [...], "duration":
seconds or null}``) when the study is made from CSV demos (:func:`describe_demos`).

Torch is imported only by the functions that hand out or return tensors: ``tell`` reads an
executed file through :func:`executed_rows` without it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

TIME, PHASE, DEMO = "time", "phase", "demo"
MAX_ROWS = 1_000_000  # an executed file longer than this is refused before it is read whole
SPAN_TOLERANCE = 1e-6  # relative: the first and last time (phase) must match what was asked


def describe_demos(source) -> dict | None:
    """``{"names": DoF columns, "duration": mean (t_end - t_0) or None}`` of CSV demonstrations
    (one table with a ``demo`` column, or a directory of per-demo files); None for other formats."""
    path = Path(source)
    files = sorted(path.glob("*.csv")) if path.is_dir() else [path] if path.suffix == ".csv" else []
    if not files:
        return None
    spans, names = [], None
    for file in files:
        with file.open(encoding="utf-8-sig", newline="") as f:
            rows = csv.reader(f)
            header = [h.strip() for h in next(rows, [])]
            names = names or [h for h in header if h not in (TIME, DEMO)]
            if TIME not in header:
                continue
            t, d = header.index(TIME), header.index(DEMO) if DEMO in header else None
            first: dict[str, tuple[float, float]] = {}
            for row in rows:
                if not row:
                    continue
                key = row[d] if d is not None else ""
                start, _ = first.get(key, (float(row[t]), 0.0))
                first[key] = (start, float(row[t]))
            spans += [end - start for start, end in first.values()]
    return {"names": names, "duration": sum(spans) / len(spans) if spans else None}


def read_columns(study) -> tuple[list[str], float | None]:
    """The study's DoF column names and duration in seconds (None: a ``phase`` column)."""
    return columns_of(study.spec, study.data.trajectories[0].shape[1])


def columns_of(spec: dict, n_dof: int) -> tuple[list[str], float | None]:
    """The DoF column names and duration in seconds (None: a ``phase`` column) of a study's spec
    (study.json) whose trajectories have ``n_dof`` DoF."""
    columns = spec.get("columns") or {}
    names = columns.get("names") or [f"q{j}" for j in range(n_dof)]
    return names, columns.get("duration")


def write_trajectory(destination, trajectory, names: list[str], duration: float | None) -> None:
    """(T, r) ``trajectory`` (a tensor) as CSV to a path or a text stream: ``time`` (0..duration s)
    or ``phase`` (0..1), then ``names``."""
    import torch

    from torchlatent._checks import DTYPE

    if not hasattr(destination, "write"):
        with Path(destination).open("w", newline="") as f:
            write_trajectory(f, trajectory, names, duration)
        return
    steps = torch.linspace(0.0, 1.0 if duration is None else duration, trajectory.shape[0], dtype=DTYPE)
    writer = csv.writer(destination, lineterminator="\n")
    writer.writerow([PHASE if duration is None else TIME, *names])
    for s, row in zip(steps.tolist(), trajectory.tolist()):
        writer.writerow([repr(s), *(repr(v) for v in row)])


def read_executed(study, number: int, path: Path):
    """The executed (T, r) trajectory (a tensor) of trial ``number`` from ``path`` (columns as
    written by :func:`write_trajectory`; DoF columns by name).

    Raises:
        ValueError: a missing column, a bad cell (naming file, line and column), fewer or more
            rows than the trial's trajectory, or a time/phase column that does not span what was
            asked (a truncated or foreign file).
    """
    from torchlatent._checks import as_tensor

    names, duration = read_columns(study)
    pending = {t.number: t for t in study.pending}
    expected = pending[number].trajectory.shape[0] if number in pending else None
    return as_tensor(executed_rows(path, names, duration, number, expected), f"--executed {path}", ndim=2)


def executed_rows(path: Path, names: list[str], duration: float | None, number: int,
                  expected: int | None) -> list[list[float]]:
    """The rows of an executed file, as :func:`read_executed` reads them (``expected``: the rows
    trial ``number`` was asked with, None: unchecked), as lists of floats."""
    clock = PHASE if duration is None else TIME
    rows = []
    with Path(path).open(encoding="utf-8-sig", newline="") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        missing = [n for n in names if n not in header]
        if missing:
            raise ValueError(f"--executed {path}: needs the columns {names}, missing {missing}")
        picks = [header.index(n) for n in names]
        span = header.index(clock) if clock in header else None
        times = []
        for line, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(rows) >= MAX_ROWS:
                raise ValueError(f"--executed {path}: more than {MAX_ROWS} rows")
            try:
                rows.append([float(row[k]) for k in picks])
                if span is not None:
                    times.append(float(row[span]))
            except (ValueError, IndexError):
                raise ValueError(f"--executed {path} line {line}: not a number in every column {names}") from None
    if expected is not None and len(rows) != expected:
        raise ValueError(f"--executed {path}: {len(rows)} rows, but trial {number} was asked with {expected} "
                         "(a truncated file?)")
    if times:
        end = 1.0 if duration is None else duration
        if abs(times[0]) > SPAN_TOLERANCE * end or abs(times[-1] - end) > SPAN_TOLERANCE * max(end, 1.0):
            raise ValueError(f"--executed {path}: column {clock!r} runs from {times[0]!r} to {times[-1]!r}, "
                             f"but the trial was asked from 0 to {end!r}")
    return rows


def finite_rows(rows: list[list[float]], path) -> list[list[float]]:
    """``rows`` of an executed file, or ValueError when one holds NaN or inf (as ``as_tensor``)."""
    if not all(math.isfinite(v) for row in rows for v in row):
        raise ValueError(f"--executed {path} contains NaN or inf")
    return rows
