"""``tell``, ``status`` and ``trials`` of a study without torch, where its files allow it.

``tell`` records the trial through pending.json (:func:`torchlatent.study.journal.tell`: the
same checks and commit point as ``Study.tell``; the method learns of it at the next ``ask``);
``status`` and ``trials`` read study.json, pending.json and rollouts.jsonl
(:func:`torchlatent.study.journal.open_journal`). Each gives None when the study must be
loaded instead: pending.json missing or stale, or ``tell --executed`` of a study whose task
computes its metrics from the executed trajectory (the task, MuJoCo, needs torch).
"""

from __future__ import annotations

import logging
from pathlib import Path

from torchlatent.study.journal import open_journal
from torchlatent.study.journal import tell as journal_tell
from torchlatent.study.run_directory import RunDirectory

logger = logging.getLogger(__name__)


def tell(run_dir: Path, number: int, reward: float | None, info: dict | None, executed: str | None,
         error: str | None) -> tuple[dict, int] | None:
    """The committed entry and the number of finished trials, or None (nothing written)."""
    read = None
    if executed:
        if task_computes_metrics(run_dir, info or {}):
            return None
        warn_unrecorded_metrics(run_dir, info or {})
        read = _executed_reader(Path(executed), number)
    return journal_tell(run_dir, number, reward, info, read, error)


def _executed_reader(path: Path, number: int):
    def read(spec: dict, n_rows: int, n_dof: int) -> list[list[float]]:
        from torchlatent.study.columns import columns_of, executed_rows, finite_rows

        return finite_rows(executed_rows(path, *columns_of(spec, n_dof), number, n_rows), path)

    return read


def warn_unrecorded_metrics(run_dir: Path, info: dict) -> None:
    """Warn, naming them, about the metrics the study declares and ``info`` lacks when it has no
    config.yaml to build the task that computes them (a study created with ``Study.create``)."""
    if (run_dir / "config.yaml").is_file():
        return
    missing = [name for name in RunDirectory.read_json(run_dir / "study.json")["metric_names"] if name not in info]
    if missing:
        logger.warning("the metrics %s are not recorded: %s has no config.yaml to build the task that computes "
                       "them (a study created with Study.create); give them with --info '{%s}'",
                       ", ".join(missing), run_dir, ", ".join(f'"{name}": VALUE' for name in missing))


def task_computes_metrics(run_dir: Path, info: dict) -> bool:
    """True when ``tell --executed`` builds the study's task to compute its metrics from the
    executed trajectory: the study declares metrics that ``info`` does not report, and its
    config.yaml names a task other than ``external``."""
    spec = RunDirectory.read_json(run_dir / "study.json")
    if not spec["metric_names"] or all(name in info for name in spec["metric_names"]):
        return False
    if not (run_dir / "config.yaml").is_file():
        return False
    import yaml

    raw = yaml.safe_load((run_dir / "config.yaml").read_text())
    return isinstance(raw, dict) and raw.get("task", {}).get("name") != "external"


def read_study(run_dir):
    """The study in ``run_dir`` for reading: from its JSON files where they allow it, else
    ``Study.load(run_dir, read_only=True)`` (torch)."""
    journal = open_journal(Path(run_dir))
    if journal is not None:
        return journal
    from torchlatent.study.study import Study

    return Study.load(run_dir, read_only=True)
