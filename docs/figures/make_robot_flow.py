"""Draw docs/figures/robot_flow.png: how your own robot drives a study (docs/robot.md).

    python docs/figures/make_robot_flow.py            # writes docs/figures/robot_flow.png

Boxes and arrows only (matplotlib); the commands are those of ``torchlatent --help``, the files
those a study's run directory holds.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

OUT = Path(__file__).resolve().parent / "robot_flow.png"

BLUE, ORANGE, GREEN, GREY, INK = "#dbe8f6", "#fde6cc", "#dff0d8", "#f2f2f2", "#222222"
MONO = {"family": "monospace"}


def box(ax, x, y, w, h, title, lines=(), color=BLUE, mono_title=True, size=10.5):
    """A rounded box with its lower-left corner at (x, y), a title and smaller lines below it."""
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.25,rounding_size=1.2",
                                fc=color, ec=INK, lw=1.1))
    top = y + h - 1.6
    ax.text(x + w / 2, top, title, ha="center", va="top", fontsize=size, weight="bold",
            **(MONO if mono_title else {}))
    for i, line in enumerate(lines):
        ax.text(x + w / 2, top - 2.9 - 2.3 * i, line, ha="center", va="top", fontsize=8.3, color="#333333")


def arrow(ax, start, end, text=None, offset=(0, 1.0), rad=0.0, color=INK, connection=None, size=8):
    ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=14, lw=1.3, color=color,
                                 connectionstyle=connection or f"arc3,rad={rad}", shrinkA=2, shrinkB=2))
    if text:
        mx, my = (start[0] + end[0]) / 2 + offset[0], (start[1] + end[1]) / 2 + offset[1]
        ax.text(mx, my, text, ha="center", va="bottom", fontsize=size, color=color)


def draw(path: Path = OUT) -> Path:
    fig, ax = plt.subplots(figsize=(11.2, 6.6))
    ax.set_xlim(0, 129)
    ax.set_ylim(0, 76)
    ax.set_aspect("equal")
    ax.axis("off")

    # 1. the demonstrations and the study's creation
    box(ax, 1, 61, 27, 11, "demos file", ["data/my_demos.csv (N, T, r)", "+ rewards (.npy / CSV)"],
        color=GREY, mono_title=False)
    box(ax, 34, 61, 46, 11, "torchlatent study CONFIG ...", [
        "create: task.name=external task.demos=...", "output.dir=RUN   (Study.create)"])
    arrow(ax, (28.5, 66.5), (33.5, 66.5))

    # 2. the loop: ask -> execute -> tell, until the budget is spent
    ax.add_patch(FancyBboxPatch((1, 25), 84, 28, boxstyle="round,pad=0.3,rounding_size=2",
                                fc="white", ec="#777777", lw=1.2, ls="--"))
    ax.text(3, 51.8, "loop until the budget is spent (then ask exits with code 2)", fontsize=9,
            style="italic", color="#555555", va="top")
    box(ax, 3, 32, 24, 14.5, "torchlatent ask", ["RUN --out next.csv", "prints number phase file",
                                                  "pending trial first", "(study.ask())"])
    box(ax, 31, 32, 24, 14.5, "execute on the robot", ["your code: ROS, a teach", "pendant, a lab script",
                                                        "-> reward, executed.csv"],
        color=ORANGE, mono_title=False, size=9.3)
    box(ax, 59, 32, 24, 14.5, "torchlatent tell", ["RUN N REWARD", "--executed executed.csv",
                                                    "or: RUN N --fail REASON", "(study.tell() / .fail())"])
    arrow(ax, (27.5, 39.2), (30.5, 39.2))
    arrow(ax, (55.5, 39.2), (58.5, 39.2))
    arrow(ax, (71, 31.5), (15, 31.5), text="next trial", offset=(0, -4.4), rad=-0.2)
    arrow(ax, (57, 60.6), (43, 46.8))
    ax.text(53.5, 54.3, "seed trials first, then search", fontsize=8.5, va="bottom")

    # 3. reading the results
    box(ax, 1, 2, 84, 15.5, "torchlatent status | trials | best | plot  RUN", color=GREEN)
    for x, lines in ((4, ["status: finished, failed, best, pending", "best: number and reward (--out best.json)"]),
                     (45, ["trials: every trial as table / CSV / JSON", "plot: summary.json, learning curve"])):
        for i, line in enumerate(lines):
            ax.text(x, 12.6 - 2.4 * i, line, fontsize=8.3, color="#333333", va="top")
    ax.text(43, 7.6 - 0.2, "they read the run directory; Study.load(RUN) in any process", ha="center",
            fontsize=8.3, color="#333333", va="top", style="italic")
    arrow(ax, (43, 24.6), (43, 18.2))
    ax.text(44.5, 21.4, "any time, also during the loop", fontsize=8.5, va="center")

    # 4. the run directory beside it
    ax.add_patch(FancyBboxPatch((88, 2), 39.5, 71, boxstyle="round,pad=0.3,rounding_size=2",
                                fc="#fbfbfb", ec=INK, lw=1.1))
    ax.text(107, 72.2, "run directory (runs/robot/)", ha="center", va="top", fontsize=10.5, weight="bold")
    files = [
        ("study.json  demos.npz", ["config, budget, the demos"], GREY),
        ("rollouts.jsonl", ["a line per told trial, appended", "and fsync'd before tell returns:",
                            "the commit point"], "#f9d5d3"),
        ("history.csv", ["a row per trial, derived", "(rebuilt from rollouts.jsonl)"], GREY),
        ("method_state.pt", ["the method's state, derived;", "the pending trials (asked,", "not yet told)"],
         GREY),
        ("plots/  summary.json", ["written by plot"], GREY),
        (".lock  .torchlatent-run", ["one writer at a time; the marker"], GREY),
    ]
    top, where = 68.4, {}
    for name, lines, color in files:
        h = 4.6 + 2.3 * len(lines)
        top -= h
        box(ax, 90.5, top, 32, h, name, lines, color=color, size=9.5)
        where[name] = (top, top + h)
        top -= 1.8
    arrow(ax, (80.5, 66.5), (90, sum(where["study.json  demos.npz"]) / 2), text="creates", offset=(0, 1.3))
    jsonl, csv, state = where["rollouts.jsonl"], where["history.csv"], where["method_state.pt"]
    arrow(ax, (83.5, 41), (90, sum(jsonl) / 2), color="#b22222")
    arrow(ax, (106.5, jsonl[0] - 0.3), (106.5, csv[1] + 0.3), color="#777777")
    arrow(ax, (122.8, sum(jsonl) / 2), (122.8, sum(state) / 2), color="#777777",
          connection="arc,angleA=0,angleB=0,armA=16,armB=16,rad=4")
    arrow(ax, (85.5, 9.5), (88, 9.5))

    fig.savefig(path, dpi=150, bbox_inches="tight", facecolor="white")
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(draw(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
