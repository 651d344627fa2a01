"""Learning curves and results table of a sweep (paper Figs. 8-9)."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import numpy as np

from .config import METHODS
from .records import read_history_csv


def collect(sweep_dir: Path) -> dict[str, list[Path]]:
    """Run directories with a summary.json, grouped by method label, latent methods first."""
    groups: dict[str, list[Path]] = {}
    for summary in sorted(Path(sweep_dir).glob("*/seed*/summary.json")):
        groups.setdefault(summary.parent.parent.name, []).append(summary.parent)
    if not groups:
        raise ValueError(f"sweep_dir {sweep_dir} holds no finished runs")
    rank = {m: i for i, m in enumerate(METHODS)}
    return dict(sorted(groups.items(), key=lambda item: (rank.get(item[0].split("-eps")[0], len(rank)), item[0])))


def results_table(groups: dict[str, list[Path]]) -> list[dict]:
    """Per method: runs, median executions to 1 cm and 3 mm over all runs (a run that never got
    there counts as infinitely many; how many got there is shown), median best distance after
    n_seed + 30 executions."""
    table = []
    for label, runs in groups.items():
        summaries = [json.loads((r / "summary.json").read_text()) for r in runs]
        to_1cm, n_1cm = _median_executions(summaries, "rollouts_to_1cm")
        to_3mm, n_3mm = _median_executions(summaries, "rollouts_to_3mm")
        table.append({"method": label, "runs": len(runs), "median_rollouts_to_1cm": to_1cm, "reached_1cm": n_1cm,
                      "median_rollouts_to_3mm": to_3mm, "reached_3mm": n_3mm,
                      "median_best_distance_after_30_search_cm":
                          100 * statistics.median(s["best_distance_after_30_search_m"] for s in summaries)})
    return table


def _median_executions(summaries: list[dict], key: str) -> tuple[float, int]:
    """Median of ``key`` with None as infinity, and how many runs have a value."""
    values = [math.inf if s[key] is None else s[key] for s in summaries]
    return statistics.median(values), sum(s[key] is not None for s in summaries)


def markdown_table(table: list[dict]) -> str:
    """The results table as Markdown."""
    def fmt(value, reached, runs):
        return f"{'> budget' if math.isinf(value) else f'{value:g}'} ({reached}/{runs} runs got there)"

    lines = ["| method | runs | median executions to 1 cm | median executions to 3 mm "
             "| best distance after n_seed + 30 executions (median, cm) |",
             "|---|---|---|---|---|"]
    for row in table:
        runs = row["runs"]
        lines.append(f"| {row['method']} | {runs} | {fmt(row['median_rollouts_to_1cm'], row['reached_1cm'], runs)} | "
                     f"{fmt(row['median_rollouts_to_3mm'], row['reached_3mm'], runs)} | "
                     f"{row['median_best_distance_after_30_search_cm']:.2f} |")
    return "\n".join(lines)


def plot_curves(groups: dict[str, list[Path]], path: Path) -> None:
    """Median and quartile band of -log10(-R) per sample, demos first, one panel per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 2.4 * len(groups)), sharex=True, sharey=True,
                             squeeze=False)
    for ax, (label, runs) in zip(axes[:, 0], groups.items()):
        histories = [read_history_csv(run / "history.csv") for run in runs]
        length = min(len(rows) for rows in histories)
        scores = np.array([[r["score"] for r in rows[:length]] for rows in histories])
        n_demo = sum(r["phase"] == "demo" for r in histories[0])
        x = np.arange(length)
        q1, med, q3 = np.percentile(scores, [25, 50, 75], axis=0)
        ax.fill_between(x[n_demo:], q1[n_demo:], q3[n_demo:], color="tab:blue", alpha=0.3, lw=0)
        ax.plot(x[n_demo:], med[n_demo:], color="tab:blue", lw=1.5,
                label=f"{label}: median, quartiles ({len(runs)} seeds)")
        ax.scatter(x[:n_demo], scores[0, :n_demo], s=8, color="tab:green", label="demonstrations")
        ax.axhline(4.0, color="grey", lw=0.8, ls="--")
        ax.set_ylabel("-log10(-R)")
        ax.legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("sample (demonstrations first, then executions)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report_sweep(sweep_dir: Path) -> str:
    """Write learning_curves.png and results.md into ``sweep_dir``; returns the table."""
    groups = collect(sweep_dir)
    plot_curves(groups, Path(sweep_dir) / "learning_curves.png")
    table = markdown_table(results_table(groups))
    (Path(sweep_dir) / "results.md").write_text(table + "\n")
    return table
