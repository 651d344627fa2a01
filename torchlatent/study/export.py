"""A study's trials as a user reads them: rows for ``torchlatent trials``, the best trial for
``torchlatent best``, the summary for ``summary.json`` and ``status``.

Every function reads a loaded :class:`torchlatent.study.study.Study` and writes nothing.
"""

from __future__ import annotations

import csv
import io
import json

from torchlatent.study.records import summarise

TRIAL_COLUMNS = ("number", "phase", "state", "reward", "wall_time_s", "error")
FORMATS = ("table", "csv", "json")


def trial_rows(study) -> list[dict]:
    """One dict per trial, finished ones in the order they finished, then pending ones by number:
    ``number, phase, state, reward, <metrics...>, wall_time_s, error`` (reward None when the
    trial failed or is pending)."""
    names = study.spec["metric_names"]
    rows = []
    for t in [*study.trials, *study.pending]:
        row = {"number": t.number, "phase": t.phase, "state": t.state,
               "reward": t.reward if t.state == "complete" else None}
        row.update({name: t.info.get(name) for name in names})
        row["wall_time_s"] = t.wall_time
        row["error"] = t.info.get("error", "")
        rows.append(row)
    return rows


def format_rows(rows: list[dict], columns: tuple[str, ...], fmt: str) -> str:
    """``rows`` as a ``table`` (aligned text), ``csv`` (floats in full precision) or ``json``."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "json":
        return json.dumps(rows, indent=1) + "\n"
    cell = (lambda v: "" if v is None else repr(v) if isinstance(v, float) else str(v)) if fmt == "csv" else \
        (lambda v: "-" if v is None or v == "" else f"{v:.6g}" if isinstance(v, float) else str(v))
    table = [list(columns), *[[cell(r.get(c)) for c in columns] for r in rows]]
    if fmt == "csv":
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows(table)
        return buffer.getvalue()
    widths = [max(len(line[i]) for line in table) for i in range(len(columns))]
    return "".join("  ".join(v.rjust(w) for v, w in zip(line, widths)).rstrip() + "\n" for line in table)


def best_record(study) -> dict | None:
    """The best finished trial as JSON-ready values (None before the first): ``trial, phase,
    reward, info, weights (D,), trajectory (T, r), executed (T', r)``."""
    best = study.best_trial
    if best is None:
        return None
    return {"trial": best.number, "phase": best.phase, "reward": best.reward, "info": best.info,
            "weights": best.weights.tolist(), "trajectory": best.trajectory.tolist(),
            "executed": best.executed.tolist()}


def study_summary(study) -> dict:
    """The summary of :func:`torchlatent.study.records.summarise` for a study, plus its budget
    and pending trials; ``best_reward_after_<k>_search`` for every k of 10, 20, 30 the study's
    budget reaches."""
    spec = study.spec
    rows = [{"phase": t.phase, "reward": t.reward if t.state == "complete" else None,
             "failed": t.state == "failed", **{n: t.info.get(n) for n in spec["metric_names"]}}
            for t in study.trials]
    search = None if spec["budget"] is None else spec["budget"] - spec["n_seed"]
    checkpoints = tuple(k for k in (10, 20, 30) if search is None or k <= search)
    summary = summarise(rows, study.data.rewards.tolist(), {k: tuple(v) for k, v in spec["goals"].items()},
                        spec["n_seed"], spec["labels"]["method"], spec["seed"], tuple(spec["metric_names"]),
                        checkpoints, study.direction)
    best = study.best_trial
    summary.update({"best_trial": None if best is None else best.number, "budget": spec["budget"],
                    "n_trials": spec["budget"], "search_budget": search,
                    "pending": [t.number for t in study.pending],
                    "wall_time_s": max((t.wall_time for t in study.trials), default=0.0)})
    return summary


def best_so_far(study) -> list[float | None]:
    """The best reward after each execution (failed trials count as executions), (n_finished,);
    the lowest so far for a study that minimises."""
    best, curve = None, []
    for t in study.trials:
        if t.state == "complete" and (best is None or study.sign * t.reward > study.sign * best):
            best = t.reward
        curve.append(best)
    return curve
