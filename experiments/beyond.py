"""Tables and figures of the 'beyond the demonstrations' latent space' study (README section).

    python experiments/beyond.py report runs/beyond         # one sweep directory per bowl below it
    python experiments/beyond.py reach [--seeds 0-9] [--methods mi-gplvm-adaptive,mi-gplvm]
        [--adaptive-options '{"explore": "residual"}']

``report``: for every sweep directory under the root (runs/beyond/E1, ...), per method label:
runs, median executions to 1 cm and 3 mm (a run that never got there counts as infinitely many)
with how many got there, median best distance after 50 and after all executions, runs ending
<= 1 mm, and the fraction of search proposals on a face of the latent search box; then the same
pooled over the bowls (sweep directories without a "-" in their name; the others, e.g. E1-no-refit,
are ablations). Writes results.md and beyond_curves.png (median best distance per execution, one
panel per bowl) into the root.

``reach``: PointReachTask with the target 2 cm below the lowest point of every demonstration
(demos of PointReachTask() stop short), 10 seed + 50 search executions; counts the runs that get
within 1 mm. mi-gplvm-adaptive runs with ``--adaptive-options`` (default: residual exploration,
which this task needs).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

import torch
from toolkit.curves import best_so_far_curves, collect, distances, first_below
from toolkit.script import run_script

REACH_TARGET = (0.5, 0.0, -0.042)  # 2 cm below the lowest executed point of the 50 demos (-0.0217)


def face_fraction(run: Path) -> float | None:
    """Fraction of search proposals with a latent coordinate on a face of the search box."""
    state = torch.load(run / "method_state.pt", weights_only=True)["method"]["method"]
    if "n_on_face" in state:
        return state["n_on_face"] / max(state["n_search"], 1)
    if "gplvm" not in state:
        return None
    latent = state["gplvm"]["gplvm"]["parameters"]["latent_variable.X"]
    low, high = latent.min(0).values, latent.max(0).values
    tol = 1e-6 * (high - low)
    points = [torch.tensor(e["point"]) for e in map(json.loads, (run / "rollouts.jsonl").read_text().splitlines())
              if e["phase"] == "search"]
    on = [bool((((p - low).abs() <= tol) | ((high - p).abs() <= tol)).any()) for p in points]
    return sum(on) / max(len(on), 1)


def table(groups: dict[str, list[Path]]) -> list[dict]:
    rows = []
    for label, runs in groups.items():
        ds = [distances(r) for r in runs]
        n = min(len(d) for d in ds)
        to_1cm = [first_below(d, 0.01) for d in ds]
        to_3mm = [first_below(d, 0.003) for d in ds]
        faces = [f for f in (face_fraction(r) for r in runs) if f is not None]
        rows.append({"method": label, "runs": len(runs), "n": n,
                     "to_1cm": (statistics.median(to_1cm), sum(map(math.isfinite, to_1cm))),
                     "to_3mm": (statistics.median(to_3mm), sum(map(math.isfinite, to_3mm))),
                     "best_50": statistics.median(min(d[:50]) for d in ds),
                     "best": statistics.median(min(d[:n]) for d in ds),
                     "le_1mm": sum(min(d[:n]) <= 0.001 for d in ds),
                     "faces": statistics.median(faces) if faces else None})
    return rows


def markdown(rows: list[dict]) -> str:
    def goal(value, reached, runs):
        return f"{'> budget' if math.isinf(value) else f'{value:g}'} ({reached}/{runs})"

    lines = ["| method | runs | median executions to 1 cm (runs that got there) | to 3 mm | "
             "median best after 50 (mm) | median best after all (mm) | runs ending <= 1 mm | "
             "search proposals on a box face |", "|" + "---|" * 8]
    for r in rows:
        faces = "-" if r["faces"] is None else f"{100 * r['faces']:.0f} %"
        lines.append(f"| {r['method']} | {r['runs']} | {goal(*r['to_1cm'], r['runs'])} | "
                     f"{goal(*r['to_3mm'], r['runs'])} | {1000 * r['best_50']:.2f} | "
                     f"{1000 * r['best']:.2f} (after {r['n']}) | {r['le_1mm']}/{r['runs']} | {faces} |")
    return "\n".join(lines)


def plot(sweeps: dict[str, dict[str, list[Path]]], path: Path) -> None:
    """Median best-so-far distance per execution, one panel per sweep, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    labels = list(dict.fromkeys(label for groups in sweeps.values() for label in groups))
    colours = {label: f"C{i}" for i, label in enumerate(labels)}
    fig, axes = plt.subplots(1, len(sweeps), figsize=(4.5 * len(sweeps), 3.6), sharey=True, squeeze=False)
    for ax, (name, groups) in zip(axes[0], sweeps.items()):
        for label, runs in groups.items():
            best = best_so_far_curves(runs)
            ax.plot(np.arange(1, best.shape[1] + 1), 1000 * np.median(best, axis=0), color=colours[label],
                    label=f"{label} ({len(runs)} runs)")
        ax.legend(fontsize=7)
        for level in (10, 3, 1):
            ax.axhline(level, color="grey", lw=0.6, ls="--")
        ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel("execution (seed + search)")
    axes[0, 0].set_ylabel("median best distance (mm)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(root: Path) -> str:
    sweeps = {d.name: collect(d) for d in sorted(root.iterdir()) if d.is_dir() and list(d.glob("*/seed*/summary.json"))}
    text = "\n\n".join(f"### {name}\n\n{markdown(table(groups))}" for name, groups in sweeps.items())
    main = {k: v for k, v in sweeps.items() if "-" not in k}
    if len(main) > 1:
        pooled: dict[str, list[Path]] = {}
        for groups in main.values():
            for label, runs in groups.items():
                pooled.setdefault(label, []).extend(runs)
        text += f"\n\n### all bowls ({', '.join(main)})\n\n{markdown(table(pooled))}"
    (root / "results.md").write_text(text + "\n")
    if main:
        plot(main, root / "beyond_curves.png")
    return text


def reach(seeds: list[int], methods: list[str], budget: int = 50, adaptive_options: dict | None = None) -> str:
    """The PointReach study with the target outside the demos' reach; returns a Markdown table."""
    from torchlatent import optimize
    from torchlatent.tasks import PointReachTask

    task = PointReachTask(target=REACH_TARGET)
    demos = PointReachTask().demonstrations(50, seed=0)
    lines = ["| method | runs < 1 mm within 60 executions | median best after 60 (mm) | median executions to 1 mm |",
             "|---|---|---|---|"]
    for method in methods:
        ds = []
        for seed in seeds:
            options = (adaptive_options or {}) if method == "mi-gplvm-adaptive" else {}
            history = optimize(task, demos, method=method, budget=budget, n_seed=10, seed=seed, progress=False,
                               **options)
            ds.append([r.info["distance_m"] for r in history.records])
            print(method, seed, f"{1000 * min(ds[-1]):.2f} mm", first_below(ds[-1], 0.001), flush=True)
        best = [min(d) for d in ds]
        lines.append(f"| {method} | {sum(b < 0.001 for b in best)}/{len(ds)} | {1000 * statistics.median(best):.2f} | "
                     f"{statistics.median(first_below(d, 0.001) for d in ds):g} |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("report")
    p.add_argument("root", type=Path)
    p = sub.add_parser("reach")
    p.add_argument("--seeds", default="0-9")
    p.add_argument("--methods", default="mi-gplvm-adaptive,mi-gplvm")
    p.add_argument("--adaptive-options", default='{"explore": "residual"}', help="JSON options of mi-gplvm-adaptive")
    args = parser.parse_args()
    if args.command == "report":
        print(report(args.root))
    else:
        first, _, last = args.seeds.partition("-")
        seeds = list(range(int(first), int(last or first) + 1))
        print(reach(seeds, args.methods.split(","), adaptive_options=json.loads(args.adaptive_options)))


if __name__ == "__main__":
    run_script(main)
