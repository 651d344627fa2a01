"""Records, tables and the figure of the reprojection study (:mod:`.reprojection_study`)."""

from __future__ import annotations

import math
from pathlib import Path

SETS = ("training", "validation")


def _grid(summary: dict, stage: str) -> dict:
    return {(r["setting"], r["set"]): r for r in summary["grid"] if r["stage"] == stage}


def _settings(summary: dict) -> list[str]:
    return list(dict.fromkeys(r["setting"] for r in summary["grid"]))


def records(summary: dict) -> list[dict]:
    """One record per setting and set of the outer splits: medians over all their demos."""
    grid = _grid(summary, "outer")
    return [{"setting": s, "set": set_name, "trajectory_error_m": grid[s, set_name]["trajectory_error_m"],
             "reward_error": grid[s, set_name]["reward_error"]} for s in _settings(summary) for set_name in SETS]


def tables(summary: dict) -> str:
    """Markdown tables: every setting; the demo counts; the rank stability of M."""
    outer, inner = _grid(summary, "outer"), _grid(summary, "inner")
    base = outer["gplvm", "validation"]["reward_error"]
    lines = [f"Selected by the inner splits: **{summary['selected']}**.", "",
             "| setting | inner-CV val. reward err. | train traj. (mm) | train reward err. | val. traj. (mm) "
             "| val. reward err. | gplvm / setting (val.) |", "|---|---|---|---|---|---|---|"]
    for s in _settings(summary):
        tr, va = outer[s, "training"], outer[s, "validation"]
        mark = " (selected)" if s == summary["selected"] else ""
        cv = inner[s, "validation"]["reward_error"]
        lines.append(f"| {s}{mark} | {cv:.2e} | {1e3 * tr['trajectory_error_m']:.1f} "
                     f"| {tr['reward_error']:.2e} | {1e3 * va['trajectory_error_m']:.1f} | {va['reward_error']:.2e} "
                     f"| {base / va['reward_error']:.2f} |")
    lines += ["", "| N demos | setting | train traj. (mm) | train reward err. | val. traj. (mm) | val. reward err. |",
              "|---|---|---|---|---|---|"]
    counts = {(r["n_demos"], r["setting"], r["set"]): r for r in summary["demo_counts"]}
    for n, s in dict.fromkeys((r["n_demos"], r["setting"]) for r in summary["demo_counts"]):
        tr, va = counts[n, s, "training"], counts[n, s, "validation"]
        lines.append(f"| {n} | {s} | {1e3 * tr['trajectory_error_m']:.1f} | {tr['reward_error']:.2e} "
                     f"| {1e3 * va['trajectory_error_m']:.1f} | {va['reward_error']:.2e} |")
    lines += ["", "| demos | N | estimator | correction | Spearman between subsamples | Spearman with reference "
              "| M_d = 0 (of 33) | max M (nats) |", "|---|---|---|---|---|---|---|---|"]
    for r in summary["stability"]:
        lines.append(f"| {r['demos']} | {r['n_demos']} | {r['estimator']} | {r['correction']} "
                     f"| {r['spearman_between_subsamples']:.2f} | {r['spearman_with_reference']:.2f} "
                     f"| {r['zeros']:.1f} | {r['max_mi']:.3f} |")
    return "\n".join(lines) + "\n"


def plot_summary(summary: dict, path: Path) -> None:
    """Like the paper's Figs. 3-6, one row per setting: median and quartiles of the reprojection
    trajectory error and log10 reward error, training and validation; then validation reward error
    against the number of demos."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outer = _grid(summary, "outer")
    names = _settings(summary)
    fig, axes = plt.subplots(1, 3, figsize=(15, 0.22 * len(names) + 2.5),
                             gridspec_kw={"width_ratios": [1, 1.2, 1.2]})
    y = list(range(len(names)))[::-1]
    for ax, key, scale, label in ((axes[0], "trajectory_error_m", 1e3, "trajectory error (mm)"),
                                  (axes[1], "reward_error", None, "log10 reward error")):
        for offset, set_name, colour in ((0.15, "training", "tab:blue"), (-0.15, "validation", "tab:red")):
            values = [[outer[s, set_name][key + q] for q in ("", "_q25", "_q75")] for s in names]
            f = _scaler(scale)
            mid = [f(v[0]) for v in values]
            err = [[m - f(v[1]) for m, v in zip(mid, values)], [f(v[2]) - m for m, v in zip(mid, values)]]
            ax.errorbar(mid, [t + offset for t in y], xerr=err, fmt="o", ms=3, color=colour, label=set_name)
        if key == "reward_error":
            base = math.log10(outer["gplvm", "validation"]["reward_error"])
            ax.axvline(base, color="k", lw=0.8, label="gplvm, validation")
            ax.axvline(base - 1, color="k", lw=0.8, ls="--", label="10x lower")
        ax.set_yticks(y, names if ax is axes[0] else [""] * len(names), fontsize=7)
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    counts = summary["demo_counts"]
    for s in dict.fromkeys(r["setting"] for r in counts):
        rows = sorted((r["n_demos"], r["reward_error"]) for r in counts
                      if r["setting"] == s and r["set"] == "validation")
        axes[2].plot([n for n, _ in rows], [math.log10(v) for _, v in rows], "o-", label=s)
    axes[2].set_xscale("log")
    axes[2].set_xlabel("number of demos N (70 % training)")
    axes[2].set_ylabel("median log10 validation reward error")
    axes[2].legend(fontsize=7)
    axes[2].grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _scaler(scale: float | None):
    """x -> scale * x, or log10(x) for scale None."""
    return (lambda v: v * scale) if scale else (lambda v: math.log10(max(v, 1e-300)))
