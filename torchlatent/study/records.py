"""history.csv and summaries of a run: the reward plus whatever metrics the task declares.

Columns: ``method, seed, rollout, phase, reward, <metrics...>, [context_0, ...], wall_time_s,
error, state``; the context columns only for a task with a context (the feeding task's bowl centre).
``state`` is ``complete`` or ``failed`` (empty for the demos); a failed trial's reward cell is
empty (the method was told the worst reward so far, rollouts.jsonl keeps it), so that a mean
over the column is not fooled. A file written before the ``state`` column existed keeps its
columns when rows are appended to it.
The demos' rows come first (phase ``demo``), then one row per finished trial, appended and
fsync'd as it finishes. ``rollout`` is the trial number; rewards and metrics are written with ``repr`` so the
file holds every bit of the float64 values.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from torchlatent.study.run_directory import RunDirectory

DIRECTIONS = ("maximize", "minimize")  # what the user's rewards are: rewards to raise or costs to lower
MAX_REWARD = 1e150  # beyond this the surrogate's squares overflow float64 (1e154 ** 2 > 1.8e308)
FIXED_COLUMNS = ("method", "seed", "rollout", "phase", "reward")
TAIL_COLUMNS = ("wall_time_s", "error", "state")
TEXT_COLUMNS = ("method", "phase", "error", "state")


class HistoryCSV:
    """Writer of a run's history.csv.

    Args:
        path: the file.
        method, seed: written into every row.
        metric_names: the task's metrics, one column each after ``reward``.
        context: (C,) the run's context, written into every row as ``context_0..``; None: no columns.
    """

    def __init__(self, path: Path, method: str, seed: int, metric_names: tuple[str, ...] = (), context=None):
        self.path = Path(path)
        self.method, self.seed = method, seed
        self.metric_names = tuple(metric_names)
        self.context = [] if context is None else [repr(float(v)) for v in context]
        self.all_columns = (FIXED_COLUMNS + self.metric_names + tuple(f"context_{i}" for i in range(len(self.context)))
                            + TAIL_COLUMNS)
        self.columns = self.all_columns
        if self.path.is_file() and self._header() == list(self.all_columns[:-1]):
            self.columns = self.all_columns[:-1]  # a file of an earlier version, without ``state``

    def _header(self) -> list[str]:
        with self.path.open(newline="") as f:
            return next(csv.reader(f), [])

    def start(self, demo_rewards: list[float], demo_metrics: list[dict]) -> None:
        """Write the file afresh: header and demo rows."""
        self.columns = self.all_columns
        rows = [self.row("", "demo", r, m, None, "", state="") for r, m in zip(demo_rewards, demo_metrics)]
        self._write("w", [self.columns, *rows])

    def append_row(self, row: list) -> None:
        """Append a row made by :meth:`row` and force it to disk."""
        self._write("a", [row])

    def row(self, number, phase: str, reward: float, metrics: dict, wall_time, error: str,
            state: str = "complete") -> list:
        """One row; a ``failed`` trial's reward cell is empty."""
        values = [_number(metrics.get(name)) for name in self.metric_names]
        stated = "state" in self.columns  # an earlier version's file: no state, a failed trial's reward written
        cell = "" if stated and state == "failed" else repr(float(reward))
        row = [self.method, self.seed, number, phase, cell, *values, *self.context,
               "" if wall_time is None else f"{wall_time:.3f}", error or "", state]
        return row if stated else row[:-1]

    def _write(self, mode: str, rows: list) -> None:
        buffer = io.StringIO()
        csv.writer(buffer).writerows(rows)
        if mode == "w":
            RunDirectory.write_atomic(self.path, buffer.getvalue().encode())
        else:  # rolled back if it fails; a torn file is rebuilt from rollouts.jsonl on the next open
            RunDirectory.append_bytes(self.path, buffer.getvalue().encode())


def _number(value) -> str:
    return "" if value is None else repr(float(value))


def read_history_csv(path) -> list[dict]:
    """Rows of a history.csv with numbers parsed (empty cells become None)."""
    rows = []
    with Path(path).open(newline="") as f:
        for row in csv.DictReader(f):
            parsed = {}
            for key, value in row.items():
                if key in TEXT_COLUMNS:
                    parsed[key] = value
                elif value == "":
                    parsed[key] = None
                elif key in ("seed", "rollout"):
                    parsed[key] = int(value)
                else:
                    parsed[key] = float(value)
            rows.append(parsed)
    return rows


def sign_of(direction: str) -> float:
    """+1 for ``"maximize"``, -1 for ``"minimize"``: the method maximises ``sign * reward``."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    return 1.0 if direction == "maximize" else -1.0


def best_value(values, direction: str = "maximize"):
    """The best of ``values`` (the highest, or the lowest for ``"minimize"``); None for none."""
    values = list(values)
    if not values:
        return None
    return max(values) if direction == "maximize" else min(values)


def summarise(rows: list[dict], demo_rewards: list[float], goals: dict, n_seed: int, method: str, seed: int,
              metric_names: tuple[str, ...], checkpoints: tuple[int, ...] = (30,), direction: str = "maximize") -> dict:
    """Best reward (and the best rollout's metrics), executions to reach each goal, failures.

    Args:
        rows: finished trials in order, each with ``phase``, ``reward``, ``failed`` and the metrics.
        goals: name -> (metric, threshold): ``rollouts_to_<name>`` counts executions (seed
            rollouts included) until the metric first falls below the threshold (None if never).
        n_seed: seed rollouts, for ``best_*_after_<k>_search`` (the best within n_seed + k) for each
            k of ``checkpoints`` that the run reached.
        direction: ``"maximize"`` (the best reward is the highest) or ``"minimize"`` (the rewards
            are costs: the best is the lowest); written into the summary.
    """
    sign = sign_of(direction)

    def best_of(subset: list[dict]) -> dict:
        scored = [r for r in subset if r["reward"] is not None]  # a failed trial's reward is empty
        return max(scored, key=lambda r: sign * r["reward"]) if scored else {}

    best = best_of(rows)
    summary = {
        "method": method,
        "seed": seed,
        "n_rollouts": len(rows),
        "n_seed_rollouts": sum(r["phase"] == "seed" for r in rows),
        "n_failed_rollouts": sum(bool(r.get("failed")) for r in rows),
        "best_reward": best.get("reward"),
        "best_demo_reward": best_value(demo_rewards, direction),
        "direction": direction,
    }
    for name in metric_names:
        summary[f"best_{name}"] = best.get(name)
    for k in (k for k in checkpoints if len(rows) >= n_seed + k):
        best_k = best_of(rows[: n_seed + k])
        summary[f"best_reward_after_{k}_search"] = best_k.get("reward")
        for name in metric_names:
            summary[f"best_{name}_after_{k}_search"] = best_k.get(name)
    for goal, (metric, threshold) in goals.items():
        summary[f"rollouts_to_{goal}"] = next(
            (i + 1 for i, r in enumerate(rows) if r.get(metric) is not None and r[metric] < threshold), None)
    return summary


def is_finite_number(value) -> bool:
    """True for a real, finite number (bools excluded)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
