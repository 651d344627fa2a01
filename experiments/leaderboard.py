"""The leaderboard: every registered method on every problem of experiments/configs/leaderboard.yaml.

    python experiments/leaderboard.py run [--config C] [--problems V1,V2,V3,R] [--methods bo-full,reps] [key=value ...]
    python experiments/leaderboard.py report [runs/leaderboard] [--out experiments/results/leaderboard]
    python experiments/leaderboard.py curves [runs/leaderboard] [--out docs/figures/leaderboard_curves.png]

``run``: the config's sweep (one variant per problem, runs/leaderboard/<problem>/<method>/seed<k>),
restricted to the problems and methods given (default: all, in the config's order), through the
sweep machinery (finished runs skipped, interrupted ones resumed); problem ``new-bowl`` runs
experiments/contextual.py's jobs with the config's ``contextual`` section into
runs/leaderboard/new-bowl.

``report``: one Markdown table: per problem, each method's median figures over its finished runs
(a run that never reached a goal counts as infinitely many executions), the best method by the
problem's headline figure and by how much it beats the runner-up; a method with fewer than 80 % of
the problem's most finished runs is shown as partial and not ranked. Headline figures:
  via-point (V*)  median closest distance to the via-point after all 30 executions (mm; lower)
  reach (R)       runs within 1 mm in the 60 executions (higher), then the median best (mm)
  feeding (E*)    median executions to 3 mm (lower), then the median best after 100 (mm)
  new-bowl        median executions to 3 mm of the warm-started runs (lower), then to 1 cm
Writes <out>.md and <out>.json (medians that are infinite, never reached, are null there).
``curves``: per problem with runs under the root, the median best-so-far distance over executions
of each method (quartiles shaded), one panel per problem, log scale.
``--keep FILE`` (default: the <out>.json already there) keeps the rows of FILE whose runs are not
under the root (run directories are not committed; a machine that re-runs one method keeps the
others' figures); such rows are marked "(kept)" in the tables. ``--keep none`` keeps nothing.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import statistics
from pathlib import Path

from toolkit.curves import best_so_far_curves, collect, distances, first_below
from toolkit.script import run_script

from torchlatent.cli.config import load_config
from torchlatent.cli.sweep import run_sweep

HERE = Path(__file__).resolve().parent
CONFIG = HERE / "configs" / "leaderboard.yaml"


def kind_of(problem: str) -> str:
    return {"V": "via-point", "R": "reach", "E": "feeding"}.get(problem[0], "new-bowl")


def _median(values) -> float:
    return statistics.median(values) if values else math.nan


def figures(kind: str, runs: list[Path]) -> dict:
    """The problem kind's figures over finished runs (medians; counts of runs)."""
    ds = [distances(r) for r in runs]
    n = min(len(d) for d in ds)
    row = {"runs": len(runs), "executions": n, "best_mm": 1000 * _median([min(d) for d in ds])}
    if kind == "via-point":
        row["le_0.2mm"] = sum(min(d) <= 2e-4 for d in ds)
        row["to_1mm"] = _median([first_below(d, 1e-3) for d in ds])
    elif kind == "reach":
        row["within_1mm"] = sum(min(d) < 1e-3 for d in ds)
        row["to_1mm"] = _median([first_below(d, 1e-3) for d in ds])
    else:
        row["to_1cm"] = _median([first_below(d, 0.01) for d in ds])
        row["to_3mm"] = _median([first_below(d, 0.003) for d in ds])
        row["best_50_mm"] = 1000 * _median([min(d[:50]) for d in ds])
    return row


def headline(kind: str, row: dict) -> tuple:
    """Sort key of a row: smaller is better."""
    if kind == "via-point":
        return (row["best_mm"],)
    if kind == "reach":
        return (-row["within_1mm"], row["best_mm"])
    if kind == "new-bowl":
        return (row["warm_to_3mm"], row["warm_to_1cm"])
    return (row["to_3mm"], row["best_mm"])


def margin(kind: str, best: dict, second: dict) -> str:
    """How much the best row beats the runner-up, in the headline figure."""
    if kind == "via-point":
        a, b = best["best_mm"], second["best_mm"]
        return f"{b / a:.2f}x closer ({a:.3f} vs {b:.3f} mm)"
    if kind == "reach":
        return (f"{best['within_1mm']} vs {second['within_1mm']} runs within 1 mm; median best "
                f"{best['best_mm']:.2f} vs {second['best_mm']:.2f} mm")
    key = "warm_to_3mm" if kind == "new-bowl" else "to_3mm"
    a, b = best[key], second[key]
    if kind == "new-bowl" and math.isinf(a) and math.isinf(b):
        a, b = best["warm_to_1cm"], second["warm_to_1cm"]
        return (f"{a:g} vs {b:g} warm-started executions to 1 cm ({b / a:.2f}x fewer; neither reaches 3 mm in "
                "more than half of its warm-started runs)")
    ratio = "" if math.isinf(a) else ("(runner-up never)" if math.isinf(b) else f"{b / a:.2f}x fewer")
    return f"{a:g} vs {b:g} executions to 3 mm {ratio}".strip()


def new_bowl_rows(root: Path) -> dict[str, dict]:
    """Per method: median executions to 1 cm / 3 mm of the new-bowl runs, scratch and warm."""
    rows = {}
    base = root / "new-bowl" / "new"
    for method_dir in sorted(p for p in base.glob("*") if p.is_dir()) if base.is_dir() else []:
        if method_dir.name in ("scratch", "warm", "warm+hint"):
            method, variants = "mi-gplvm", base
        else:
            method, variants = method_dir.name, method_dir
        if method in rows:
            continue
        row = {}
        for variant in ("scratch", "warm"):
            results = [json.loads(f.read_text()) for f in sorted((variants / variant).glob("seed*/result.json"))]
            inf = lambda v: math.inf if v is None else v
            row[f"{variant}_runs"] = len(results)
            row[f"{variant}_to_1cm"] = _median([inf(r["to_1cm"]) for r in results])
            row[f"{variant}_to_3mm"] = _median([inf(r["to_3mm"]) for r in results])
            row[f"{variant}_reached_3mm"] = sum(r["to_3mm"] is not None for r in results)
        if row["warm_runs"]:
            rows[method] = row
    return rows


def _reached(row: dict, variant: str) -> str:
    """'k/n' runs of the variant that reached 3 mm ('?' for a kept row of an older report)."""
    k = row.get(f"{variant}_reached_3mm")
    return f"{'?' if k is None else k}/{row[f'{variant}_runs']}"


def _loose(value):
    """The inverse of :func:`_strict`: None (never reached) back to infinity."""
    if isinstance(value, dict):
        return {k: _loose(v) for k, v in value.items()}
    return math.inf if value is None else value


def keep_rows(data: dict, kept: dict) -> None:
    """Add to ``data`` every (problem, method) row of ``kept`` (an earlier report's JSON) that
    ``data`` lacks, marked ``kept``."""
    for name, entry in kept.items():
        target = data.setdefault(name, {"kind": entry["kind"], "methods": {}})
        for method, row in entry["methods"].items():
            if method not in target["methods"]:
                target["methods"][method] = {**_loose(row), "kept": True}


def finished_runs(root: Path) -> dict[str, dict[str, list[Path]]]:
    """Per problem folder under ``root`` (the new bowl aside), its finished runs by method, in
    name order; problems without finished runs are left out."""
    problems = sorted(p for p in root.iterdir() if p.is_dir() and p.name != "new-bowl") if root.is_dir() else []
    runs = {}
    for problem in problems:
        try:
            runs[problem.name] = collect(problem)
        except ValueError:
            continue
    return runs


def report(root: Path, kept: dict | None = None) -> tuple[str, dict]:
    """The Markdown table and its data (with the rows of ``kept`` that the runs lack)."""
    data, lines = {}, []
    for name, groups in finished_runs(root).items():
        kind = kind_of(name)
        data[name] = {"kind": kind, "methods": {m: figures(kind, runs) for m, runs in groups.items()}}
    new = new_bowl_rows(root) if (root / "new-bowl").is_dir() else {}
    if new:
        data["new-bowl"] = {"kind": "new-bowl", "methods": new}
    keep_rows(data, kept or {})
    order = "VREn"
    data = dict(sorted(data.items(), key=lambda e: (order.index(e[0][0]) if e[0][0] in order else 9, e[0])))
    for name, entry in data.items():
        kind, rows = entry["kind"], entry["methods"]
        label = {m: f"{m} (kept)" if r.get("kept") else m for m, r in rows.items()}
        most = max(_count(r) for r in rows.values())
        ranked = sorted((m for m, r in rows.items() if _count(r) >= 0.8 * most), key=lambda m: headline(kind, rows[m]))
        label.update({m: f"{label[m]} (partial: not ranked)" for m in rows if m not in ranked})
        entry["best"] = ranked[0]
        entry["margin"] = margin(kind, rows[ranked[0]], rows[ranked[1]]) if len(ranked) > 1 else "only method run"
        lines += [f"### {name} ({kind})", ""]
        if kind == "via-point":
            lines += ["| method | runs | median best after 30 (mm) | runs <= 0.2 mm | median executions to 1 mm |",
                      "|---|---|---|---|---|"]
            lines += [f"| {label[m]} | {r['runs']} | {r['best_mm']:.3f} | {r['le_0.2mm']}/{r['runs']} | "
                      f"{r['to_1mm']:g} |" for m, r in rows.items()]
        elif kind == "reach":
            lines += ["| method | runs | runs within 1 mm in 60 | median best after 60 (mm) | "
                      "median executions to 1 mm |",
                      "|---|---|---|---|---|"]
            lines += [f"| {label[m]} | {r['runs']} | {r['within_1mm']}/{r['runs']} | {r['best_mm']:.2f} | "
                      f"{r['to_1mm']:g} |" for m, r in rows.items()]
        elif kind == "feeding":
            lines += ["| method | runs | median executions to 1 cm | to 3 mm | median best after 50 (mm) | "
                      "median best after 100 (mm) |", "|---|---|---|---|---|---|"]
            lines += [f"| {label[m]} | {r['runs']} | {r['to_1cm']:g} | {r['to_3mm']:g} | {_cell(r, 'best_50_mm')} | "
                      f"{r['best_mm']:.2f} |" for m, r in rows.items()]
        else:
            lines += ["| method | runs (scratch / warm) | scratch: executions to 1 cm / 3 mm (runs reaching 3 mm) | "
                      "warm: to 1 cm / 3 mm (runs reaching 3 mm) |", "|---|---|---|---|"]
            lines += [f"| {label[m]} | {r['scratch_runs']} / {r['warm_runs']} | {r['scratch_to_1cm']:g} / "
                      f"{r['scratch_to_3mm']:g} ({_reached(r, 'scratch')}) | {r['warm_to_1cm']:g} / "
                      f"{r['warm_to_3mm']:g} ({_reached(r, 'warm')}) |" for m, r in rows.items()]
        lines += ["", f"Best: **{entry['best']}**, {entry['margin']}.", ""]
    summary = ["| problem | kind | methods (finished runs each) | best method | by how much |", "|---|---|---|---|---|"]
    summary += [f"| {name} | {e['kind']} | {', '.join(f'{m} ({_runs(r)})' for m, r in e['methods'].items())} | "
                f"{e['best']} | {e['margin']} |" for name, e in data.items()]
    sources = sorted({r["source"] for e in data.values() for r in e["methods"].values() if r.get("kept")
                      and r.get("source")})
    if any(r.get("kept") for e in data.values() for r in e["methods"].values()):
        summary += ["", "Rows marked (kept) are an earlier report's figures whose run directories are not under "
                    f"{root}" + "".join(f"; some from the {s}" for s in sources) + "."]
    return "\n".join(summary + [""] + lines), data


def _strict(value):
    """``value`` with every non-finite number as None (never reached / not measured): strict JSON."""
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _cell(row: dict, key: str) -> str:
    """A figure to two decimals, or "-" where a kept row does not have it."""
    value = row.get(key, math.nan)
    return "-" if math.isnan(value) else f"{value:.2f}"


def _count(row: dict) -> int:
    """Finished runs of a row (warm-started runs for the new bowl)."""
    return row["runs"] if "runs" in row else row["warm_runs"]


def _runs(row: dict) -> str:
    return str(row["runs"]) if "runs" in row else f"{row['scratch_runs']}+{row['warm_runs']}"


def plot_curves(root: Path, out: Path) -> None:
    """Median (and quartiles) of the best-so-far distance per execution, per method and problem."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    groups = {name: methods for name, methods in finished_runs(root).items() if len(methods) > 1}  # a comparison
    if not groups:
        raise SystemExit(f"{root} holds no problem with finished runs of two methods")
    labels = list(dict.fromkeys(m for methods in groups.values() for m in methods))
    colour = {m: plt.get_cmap("tab10")(i % 10) for i, m in enumerate(labels)}
    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.6), squeeze=False)
    for ax, (name, methods) in zip(axes[0], groups.items()):
        for method, runs in methods.items():
            best = 1000 * best_so_far_curves(runs)
            x = np.arange(1, best.shape[1] + 1)
            ax.plot(x, np.median(best, 0), label=method, color=colour[method],
                    lw=2.4 if method == "mi-gplvm-hybrid" else 1.2)
            ax.fill_between(x, *np.percentile(best, [25, 75], 0), color=colour[method], alpha=0.1)
        ax.set(title=f"{name} ({kind_of(name)})", xlabel="executions", yscale="log")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("best distance so far (mm)")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)


def _contextual_script():
    """experiments/contextual.py (the new-bowl jobs and its config section), imported by name so
    that its worker processes can import it too."""
    import contextual

    return contextual


def run(config_path: Path, problems: list[str] | None, methods: list[str] | None, overrides: list[str] = ()) -> None:
    contextual = _contextual_script()
    config = load_config(config_path, overrides, sections=contextual.SECTION)
    variants = config["sweep"]["variants"]
    chosen = problems or [*variants, "new-bowl"]
    unknown = [p for p in chosen if p not in variants and p != "new-bowl"]
    if unknown:
        raise SystemExit(f"--problems: unknown problem {unknown[0]!r}; problems: {[*variants, 'new-bowl']}")
    sweep = copy.deepcopy(config)
    sweep["sweep"]["variants"] = {p: variants[p] for p in chosen if p != "new-bowl"}
    if methods:
        bad = [m for m in methods if m not in config["sweep"]["methods"]]
        if bad:
            raise SystemExit(f"--methods: {bad[0]!r} is not in sweep.methods {config['sweep']['methods']}")
        sweep["sweep"]["methods"] = [m for m in config["sweep"]["methods"] if m in methods]
    if sweep["sweep"]["variants"]:
        for line in run_sweep(sweep):
            print(line, flush=True)
    if "new-bowl" in chosen:
        new = copy.deepcopy(config)
        new["sweep"]["variants"] = {}
        new["output"]["dir"] = str(Path(config["output"]["dir"]) / "new-bowl")
        if methods:
            new["contextual"]["new_bowl_methods"] = [m for m in new["contextual"]["new_bowl_methods"] if m in methods]
        contextual.run_all(new, Path(new["output"]["dir"]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run")
    p.add_argument("--config", type=Path, default=CONFIG)
    p.add_argument("--problems", default="")
    p.add_argument("--methods", default="")
    p.add_argument("overrides", nargs="*", help="dotted key=value overrides of the config, e.g. a method option "
                   "and an output.dir of its own (method.mi_gplvm_hybrid.full_expand=0.5 output.dir=runs/lb-x0.5)")
    p = sub.add_parser("report")
    p.add_argument("root", type=Path, nargs="?", default=Path("runs/leaderboard"))
    p.add_argument("--out", type=Path, default=HERE / "results" / "leaderboard")
    p.add_argument("--keep", default="", help="an earlier report's JSON whose rows the runs lack (default: "
                   "<out>.json; 'none': keep nothing)")
    p = sub.add_parser("curves")
    p.add_argument("root", type=Path, nargs="?", default=Path("runs/leaderboard"))
    p.add_argument("--out", type=Path, default=HERE.parent / "docs" / "figures" / "leaderboard_curves.png")
    args = parser.parse_args()
    if args.command == "curves":
        plot_curves(args.root, args.out)
    elif args.command == "run":
        split = lambda s: [x for x in s.split(",") if x] or None
        run(args.config, split(args.problems), split(args.methods), args.overrides)
    else:
        keep = Path(args.keep) if args.keep else args.out.with_suffix(".json")
        kept = json.loads(keep.read_text()) if args.keep != "none" and keep.is_file() else {}
        text, data = report(args.root, kept)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".md").write_text(text + "\n")
        args.out.with_suffix(".json").write_text(json.dumps(_strict(data), indent=1, allow_nan=False) + "\n")
        print(text)


if __name__ == "__main__":
    run_script(main)
