"""On-disk record of a run: ``rollouts.jsonl`` (source of truth) and ``history.csv``.

Every rollout is appended to both files and flushed to disk before the next one starts, so an
interrupted run loses nothing; ``history.csv`` can always be rebuilt from ``rollouts.jsonl``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import torch

from ..history import RolloutRecord
from ..task import Rollout

CSV_COLUMNS = ("method", "seed", "rollout", "phase", "reward", "distance_m", "score", "wall_time_s", "error")


def score(reward: float) -> float:
    """-log10(-R), the paper's plotted reward (> 4 means within 1 cm for Eq. 18)."""
    return -math.log10(max(-reward, 1e-300))


class RunRecords:
    """Append-only writer and reader of a run's rollouts.

    Args:
        directory: the run's output directory.
        method, seed: written into every CSV row.
    """

    def __init__(self, directory: Path, method: str, seed: int):
        self.directory = Path(directory)
        self.jsonl = self.directory / "rollouts.jsonl"
        self.csv = self.directory / "history.csv"
        self.method, self.seed = method, seed

    def read(self) -> list[dict]:
        """Rollouts recorded so far; a torn last line (a crash mid-write) is dropped from the file."""
        if not self.jsonl.exists():
            return []
        lines = self.jsonl.read_text().splitlines(keepends=True)
        entries = []
        for line in lines:
            try:
                entries.append(json.loads(line))
            except json.JSONDecodeError:
                break
        if len(entries) < len(lines):
            self.jsonl.write_text("".join(lines[: len(entries)]))
        return entries

    @staticmethod
    def as_replay(entries: list[dict]) -> list[tuple[torch.Tensor, Rollout]]:
        """(commanded trajectory, Rollout) pairs for :class:`torchlatent.replay.ReplayTask`."""
        as_t = lambda x: torch.tensor(x, dtype=torch.float64)
        return [(as_t(e["commanded"]), Rollout(as_t(e["executed"]), e["reward"], e["info"])) for e in entries]

    def start(self, demo_rewards: torch.Tensor, demo_distances: list[float], entries: list[dict]) -> None:
        """Write history.csv afresh: demo rows, then the rows of already recorded rollouts."""
        with self.csv.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(CSV_COLUMNS)
            for reward, distance in zip(demo_rewards.tolist(), demo_distances):
                writer.writerow(self._row("", "demo", reward, distance, "", {}))
            for e in entries:
                writer.writerow(self._row(e["rollout"], e["phase"], e["reward"], e["info"].get("distance_m", ""),
                                          e["wall_time"], e["info"]))
        if not entries:
            self.jsonl.write_text("")

    def append(self, record: RolloutRecord) -> None:
        """Append one rollout to both files and force it to disk."""
        entry = {
            "rollout": record.rollout, "phase": record.phase, "reward": record.reward,
            "wall_time": record.wall_time, "info": _jsonable(record.info),
            "point": record.latent.tolist(), "weights": record.weights.tolist(),
            "commanded": record.commanded.tolist(), "executed": record.executed.tolist(),
        }
        with self.jsonl.open("a") as f:
            f.write(json.dumps(entry) + "\n")
            f.flush()
            os.fsync(f.fileno())
        with self.csv.open("a", newline="") as f:
            csv.writer(f).writerow(self._row(record.rollout, record.phase, record.reward,
                                             record.info.get("distance_m", ""), record.wall_time, record.info))
            f.flush()
            os.fsync(f.fileno())

    def _row(self, rollout, phase: str, reward: float, distance, wall_time, info: dict) -> list:
        return [self.method, self.seed, rollout, phase, repr(float(reward)),
                "" if distance in ("", None) else repr(float(distance)), f"{score(reward):.6f}",
                "" if wall_time == "" else f"{wall_time:.3f}", info.get("error", "")]


def _jsonable(info: dict) -> dict:
    return {k: (v.item() if torch.is_tensor(v) else v) for k, v in info.items()}


def read_history_csv(path) -> list[dict]:
    """Rows of a history.csv with numbers parsed (empty cells become None)."""
    rows = []
    with Path(path).open(newline="") as f:
        for row in csv.DictReader(f):
            parsed = {}
            for key, value in row.items():
                if key in ("method", "phase", "error"):
                    parsed[key] = value
                elif value == "":
                    parsed[key] = None
                elif key in ("seed", "rollout"):
                    parsed[key] = int(value)
                else:
                    parsed[key] = float(value)
            rows.append(parsed)
    return rows
