"""The results table of the Gymnasium leaderboard problem (experiments/configs/leaderboard_gym.yaml).

    python experiments/leaderboard_gym.py runs/leaderboard_gym > experiments/results/leaderboard_gym.md

Per method label (one folder of seed runs under the sweep's output.dir), over its finished runs:
the median (and range) of the best episode return within all executions, the runs whose best
beats the best demonstration's return and the median execution at which it first did (a run
that never did counts as infinitely many), the runs whose best beats the return of the ProMP
mean of the demos (the ProMP fitted to them, its mean weights executed: the smoothing of the
fit alone beats every noisy demonstration), the median fingertip distance of the best-return
episode, the runs with an episode ending within 2 cm / 1 cm of the target, failed rollouts and
the median wall time of a run. Rows are sorted by the median best return.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

from toolkit.script import run_script

from torchlatent.cli.config import load_config
from torchlatent.cli.runner import load_demos, make_task
from torchlatent.primitives.promp import ProMP
from torchlatent.study.records import read_history_csv


def first_above(values: list[float], threshold: float) -> float:
    """1-based execution at which a value first exceeds ``threshold`` (inf: never)."""
    return next((i for i, v in enumerate(values, 1) if v > threshold), math.inf)


def promp_references(run: Path) -> tuple[float, float]:
    """Returns of the ProMP mean of a run's demos and of the best ProMP fit of one demo."""
    config = load_config(run / "config.yaml")
    task = make_task(config)
    demos = load_demos(config, task)
    promp = ProMP(n_basis=config["method"]["n_basis"])
    weights = promp.fit(demos)
    n_steps = demos.shape[1]
    mean = task.rollout(promp.trajectory(weights.mean(0), n_steps)).reward
    return mean, max(task.rollout(promp.trajectory(w, n_steps)).reward for w in weights)


def label_rows(root: Path) -> list[dict]:
    """One row per method label under ``root`` (finished runs only)."""
    rows, reference = [], None
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        runs = sorted(p for p in folder.glob("seed*") if (p / "summary.json").is_file())
        if not runs:
            continue
        summaries = [json.loads((p / "summary.json").read_text()) for p in runs]
        tables = [read_history_csv(p / "history.csv") for p in runs]
        histories = [[r for r in t if r["phase"] != "demo"] for t in tables]
        demos = [r for r in tables[0] if r["phase"] == "demo"]
        best_demo = summaries[0]["best_demo_reward"]
        beats = [first_above([r["reward"] for r in h], best_demo) for h in histories]
        best = [s["best_reward"] for s in summaries]
        reference = reference or promp_references(runs[0])
        rows.append({
            "label": folder.name, "runs": len(runs), "executions": summaries[0]["n_rollouts"], "best_demo": best_demo,
            "best_demo_distance": max(demos, key=lambda r: r["reward"])["distance_m"],
            "closest_demo": min(r["distance_m"] for r in demos), "n_demos": len(demos),
            "best": statistics.median(best), "best_min": min(best), "best_max": max(best),
            "beat": sum(math.isfinite(b) for b in beats), "to_beat": statistics.median(beats),
            "promp_mean": reference[0], "promp_best_fit": reference[1],
            "beat_mean": sum(b > reference[0] for b in best),
            "distance": statistics.median(s["best_distance_m"] for s in summaries),
            "within_2cm": sum(s.get("rollouts_to_2cm") is not None for s in summaries),
            "within_1cm": sum(s.get("rollouts_to_1cm") is not None for s in summaries),
            "failed": sum(s["n_failed_rollouts"] for s in summaries),
            "wall": statistics.median(s["wall_time_s"] for s in summaries),
        })
    return sorted(rows, key=lambda r: -r["best"])


def table(rows: list[dict]) -> str:
    """The markdown table of :func:`label_rows`."""
    if not rows:
        raise SystemExit("no finished runs")
    n = rows[0]["executions"]
    lines = [f"{rows[0]['n_demos']} demonstrations: the best return {rows[0]['best_demo']:.3f} (its fingertip ends "
             f"{100 * rows[0]['best_demo_distance']:.2f} cm from the target); the closest ends "
             f"{100 * rows[0]['closest_demo']:.2f} cm from it. The ProMP fit alone does better: its mean weights "
             f"return {rows[0]['promp_mean']:.3f}, the best fit of one demo {rows[0]['promp_best_fit']:.3f}. "
             f"{n} executions per run "
             f"({rows[0]['executions'] - 10} search after 10 seed); medians over the finished seeds.", "",
             "| method | runs | best return (median, range) | runs beating the best demo | executions to beat it "
             "(median) | runs beating the ProMP mean | fingertip distance of the best episode (cm) "
             "| runs within 2 cm / 1 cm | failed rollouts | wall time of a run (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        to_beat = "-" if math.isinf(r["to_beat"]) else f"{r['to_beat']:g}"
        lines.append(f"| {r['label']} | {r['runs']} | {r['best']:.3f} ({r['best_min']:.3f} .. {r['best_max']:.3f}) "
                     f"| {r['beat']}/{r['runs']} | {to_beat} | {r['beat_mean']}/{r['runs']} "
                     f"| {100 * r['distance']:.2f} "
                     f"| {r['within_2cm']}/{r['runs']} / {r['within_1cm']}/{r['runs']} | {r['failed']} "
                     f"| {r['wall']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="the sweep's output.dir")
    print(table(label_rows(parser.parse_args().root)))


if __name__ == "__main__":
    run_script(main)
