"""Figures of a study: the best reward so far over executions, and the best value so far of each
goal's metric with the goal's threshold (the task's own metric, labelled with its name)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from torchlatent.study.export import best_so_far  # noqa: E402
from torchlatent.study.records import best_value  # noqa: E402


def plot_study(study, folder: Path) -> list[Path]:
    """``learning_curve.png`` (:func:`study_figure`) in ``folder``; returns the files written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fig = study_figure(study)
    path = folder / "learning_curve.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def study_figure(study):
    """Best reward so far (the lowest for a study that minimises) against executions (seed and
    search trials alike, failed ones included), one panel more per goal metric (lower is better,
    the goal's threshold drawn and named after the goal and the metric)."""
    goals = study.spec["goals"]
    metrics = list(dict.fromkeys(metric for metric, _ in goals.values()))
    fig, axes = plt.subplots(1 + len(metrics), 1, figsize=(7, 3 + 2.5 * len(metrics)), squeeze=False)
    executions = list(range(1, study.n_finished + 1))
    ax = axes[0, 0]
    ax.step(executions, best_so_far(study), where="post", color="tab:blue", label="best so far")
    ax.scatter(executions, [t.reward if t.state == "complete" else None for t in study.trials], s=10,
               color="grey", label="trials")
    if study.data.rewards.numel():
        ax.axhline(best_value(study.data.rewards.tolist(), study.direction), color="tab:green", lw=0.8, ls=":",
                   label="best demo")
    ax.set_ylabel("reward" if study.direction == "maximize" else "reward (a cost: minimised)")
    for ax, metric in zip(axes[1:, 0], metrics):
        best, curve = None, []
        for t in study.trials:
            value = t.info.get(metric) if t.state == "complete" else None
            if value is not None and (best is None or value < best):
                best = value
            curve.append(best)
        ax.step(executions, curve, where="post", color="tab:blue", label=f"best {metric} so far")
        for name, (goal_metric, threshold) in goals.items():
            if goal_metric == metric:
                ax.axhline(threshold, color="grey", lw=0.8, ls="--")
                ax.annotate(f"{name}: {metric} < {threshold:g}", (1, threshold), fontsize=8,
                            xytext=(2, 2), textcoords="offset points")
        ax.set_ylabel(metric)
    for ax in axes[:, 0]:
        ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel("executions (seed + search trials)")
    axes[0, 0].set_title(f"{study.spec['labels']['method']}, seed {study.spec['seed']}")
    fig.tight_layout()
    return fig
