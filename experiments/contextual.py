"""A new bowl position in a handful of executions: warm start across contexts, the ProMP hint.

    python experiments/contextual.py experiments/configs/contextual.yaml [key=value ...] [--report-only]

(a) ``contextual.earlier_bowls`` are learned from scratch (n_seed + earlier_budget executions);
then for each of ``sweep.seeds`` a new bowl 2-6 cm from every earlier one (drawn with
``contextual.new_bowl_seed``) is learned by each of ``contextual.new_bowl_methods`` (default:
``method.name``, which also learns the earlier bowls) in each of ``contextual.variants``: from
scratch, warm-started from the earlier runs, and warm-started with the ProMP conditioned on the
new bowl as first proposal (``warm+hint``).
(b) the walking bowl: for each of ``contextual.walking_seeds``, ``contextual.walking_bowls`` in
order, the first from scratch, each later one warm-started from all before it.

Every run stops at ``stop_distance`` (walking: ``walking_stop_distance``) or after its executions
(scratch / warm); an interrupted run is resumed. Each run writes
``result.json`` next to its study files; finished runs are skipped when the script runs again.
Writes ``results.md`` and ``contextual_new_bowl.png``, ``contextual_walking.png`` to output.dir;
``--report-only`` writes them from the runs finished so far and starts none.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path

import torch
from toolkit.script import config_arguments, run_script

from torchlatent import optimize
from torchlatent.cli.config import load_config
from torchlatent.cli.runner import load_demos
from torchlatent.methods import config_section, registry
from torchlatent.tasks import FeedingTask
from torchlatent.tasks.base import StopRun

VARIANTS = ("scratch", "warm", "warm+hint")

# This script's own config section (contextual.*), declared to the package's config loader.
SECTION = {"contextual": {
    "earlier_bowls": [],  # learned first, from scratch, with n_seed + earlier_budget executions each
    "earlier_budget": 30,
    "new_bowl_seed": 0,  # new bowl k (for sweep.seeds[k]) drawn with this seed ...
    "new_bowl_distance": [0.02, 0.06],  # ... this far (m) from every earlier bowl
    "scratch_executions": 50,  # at most, per run from scratch ...
    "warm_executions": 20,  # ... and per warm-started run
    "stop_distance": 0.003,  # a run stops once this close (m)
    "new_bowl_methods": [],  # the methods learning the new bowls ([]: method.name)
    "variants": ["scratch", "warm", "warm+hint"],  # how each of them learns a new bowl
    "walking_bowls": [],  # the walking bowl: positions in order, each warm-started from all before
    "walking_seeds": [0],
    "walking_stop_distance": 0.01,  # a walking-bowl run stops once this close (m)
}}


def new_bowls(config: dict) -> list[list[float]]:
    """One bowl per seed, uniformly in the square 6 cm around the earlier bowls' centroid, kept if
    its distance to every earlier bowl lies in ``new_bowl_distance``."""
    c = config["contextual"]
    earlier = torch.tensor(c["earlier_bowls"], dtype=torch.float64)
    low, high = c["new_bowl_distance"]
    g = torch.Generator().manual_seed(c["new_bowl_seed"])
    bowls = []
    while len(bowls) < len(config["sweep"]["seeds"]):
        xy = earlier[:, :2].mean(0) + 0.06 * (2 * torch.rand(2, generator=g, dtype=torch.float64) - 1)
        bowl = torch.cat([xy, earlier[:, 2].mean().reshape(1)])
        distance = (earlier - bowl).norm(dim=1)
        if ((distance >= low) & (distance <= high)).all():
            bowls.append([round(v, 4) for v in bowl.tolist()])
    return bowls


def methods_and_variants(config: dict) -> list[tuple[str, str]]:
    """(method, variant) of every new-bowl run, checked against the registry and VARIANTS."""
    c = config["contextual"]
    methods = c["new_bowl_methods"] or [config["method"]["name"]]
    for method in methods:
        if method not in registry():
            raise ValueError(f"config key 'contextual.new_bowl_methods' has unknown method {method!r}")
    for variant in c["variants"]:
        if variant not in VARIANTS:
            raise ValueError(f"config key 'contextual.variants' has {variant!r}; choose from {list(VARIANTS)}")
    return [(method, variant) for method in methods for variant in c["variants"]]


def run_label(config: dict, method: str, variant: str) -> str:
    """A new-bowl run's name in the table: the variant, after the method unless it is ``method.name``."""
    return variant if method == config["method"]["name"] else f"{method} {variant}"


def learn(config: dict, bowl, directory: Path, seed: int, executions: int, warm_start=(), hint=False,
          stop: float | None = None, method: str | None = None) -> dict:
    """One run of ``method`` (default ``method.name``) on ``bowl`` until ``stop`` (default
    ``stop_distance``) or ``executions``; its result.json. An interrupted run is resumed."""
    result_file = directory / "result.json"
    if result_file.exists():
        return json.loads(result_file.read_text())
    m = config["method"]
    method = method or m["name"]
    stop = config["contextual"]["stop_distance"] if stop is None else stop
    task = FeedingTask(bowl=bowl)

    def until_close(record, history):
        if record.info["distance_m"] < stop:
            raise StopRun

    start = time.time()
    try:
        optimize(task, load_demos(config, task), method, executions - m["n_seed"], m["n_seed"], seed,
                 directory=directory, n_basis=m["n_basis"], progress=False, callback=until_close,
                 warm_start=[str(d) for d in warm_start], via_point_hint=hint, **m[config_section(method)])
    except StopRun:
        pass
    entries = [json.loads(line) for line in (directory / "rollouts.jsonl").read_text().splitlines()]
    distances = [e["info"]["distance_m"] for e in entries]
    phases = [e["phase"] for e in entries]
    reached = lambda threshold: next((i + 1 for i, d in enumerate(distances) if d < threshold), None)
    result = {"bowl": bowl, "seed": seed, "executions": len(distances), "to_1cm": reached(0.01),
              "to_3mm": reached(0.003), "first_distance_m": distances[0], "best_distance_m": min(distances),
              "seed_trials": phases.count("seed"), "warm_runs": len(warm_start), "wall_s": time.time() - start}
    result_file.write_text(json.dumps(result, indent=1))
    return result


def walking(config: dict, out: Path, seed: int) -> list[dict]:
    """The walking bowl for one seed: each position warm-started from all earlier positions."""
    c, results, done = config["contextual"], [], []
    for k, bowl in enumerate(c["walking_bowls"]):
        directory = out / "walking" / f"seed{seed}" / f"position{k + 1}"
        executions = c["warm_executions"] if done else c["scratch_executions"]
        results.append(learn(config, bowl, directory, seed, executions, warm_start=done,
                             stop=c["walking_stop_distance"]))
        done = done + [directory]
    return results


def jobs(config: dict, out: Path) -> list[tuple[str, tuple, list[str]]]:
    """(name, call, names it waits for), in the order they are started."""
    c, m = config["contextual"], config["method"]
    earlier = [(f"earlier{k}", ("learn", bowl, str(out / "earlier" / f"bowl{k}"), 100 + k,
                                m["n_seed"] + c["earlier_budget"], (), False, m["name"]), [])
               for k, bowl in enumerate(c["earlier_bowls"])]
    earlier_dirs = [str(out / "earlier" / f"bowl{k}") for k in range(len(c["earlier_bowls"]))]
    new = {v: [] for v in VARIANTS}
    for seed, bowl in zip(config["sweep"]["seeds"], new_bowls(config)):
        for method, variant in methods_and_variants(config):
            warm = earlier_dirs if variant != "scratch" else ()
            executions = c["scratch_executions"] if variant == "scratch" else c["warm_executions"]
            folder = out / "new" if method == config["method"]["name"] else out / "new" / method
            call = ("learn", bowl, str(folder / variant / f"seed{seed}"), seed, executions, tuple(warm),
                    variant == "warm+hint", method)
            new[variant].append((f"{run_label(config, method, variant)}/seed{seed}", call,
                                 [name for name, _, _ in earlier] if warm else []))
    walks = [(f"walking/seed{s}", ("walking", str(out), s), []) for s in c["walking_seeds"]]
    return earlier + new["warm+hint"] + new["warm"] + walks[:1] + new["scratch"] + walks[1:]


def finished(config: dict, out: Path) -> dict:
    """The results of the jobs whose runs have all finished (walking: the positions done in order)."""
    done = {}
    for name, (kind, *args), _ in jobs(config, out):
        if kind == "learn" and (Path(args[1]) / "result.json").exists():
            done[name] = json.loads((Path(args[1]) / "result.json").read_text())
        if kind == "walking":
            files = [out / "walking" / f"seed{args[1]}" / f"position{k + 1}" / "result.json"
                     for k in range(len(config["contextual"]["walking_bowls"]))]
            results = [json.loads(f.read_text()) for f in files if f.exists()]
            if results:
                done[name] = results
    return done


def _run(config: dict, call: tuple):
    kind, *args = call
    if kind == "walking":
        return walking(config, Path(args[0]), args[1])
    bowl, directory, seed, executions, warm, hint, method = args
    return learn(config, bowl, Path(directory), seed, executions, [Path(d) for d in warm], hint, method=method)


def run_all(config: dict, out: Path) -> dict:
    """Every job, ``sweep.workers`` at a time, each started once the jobs it waits for are done."""
    todo, running, done = jobs(config, out), {}, {}
    with ProcessPoolExecutor(config["sweep"]["workers"], mp_context=get_context("spawn")) as pool:
        while todo or running:
            for job in [j for j in todo if all(w in done for w in j[2])][: config["sweep"]["workers"] - len(running)]:
                todo.remove(job)
                running[pool.submit(_run, config, job[1])] = job[0]
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                name = running.pop(future)
                done[name] = future.result()
                print(name, json.dumps(done[name]), flush=True)
    return done


def _median(values) -> str:
    """Median with None (never got there) as infinity, and how many got there."""
    filled = [math.inf if v is None else v for v in values]
    median = statistics.median(filled)
    return f"{'> budget' if math.isinf(median) else f'{median:g}'} ({sum(v is not None for v in values)}/{len(values)})"


def report(config: dict, out: Path, done: dict) -> str:
    """results.md and the two figures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seeds = config["sweep"]["seeds"]
    labels = [run_label(config, method, variant) for method, variant in methods_and_variants(config)]
    rows = ["| run | runs | median executions to 1 cm | median executions to 3 mm | median first execution (mm) "
            "| median best (mm) | median seed trials |", "|" + "---|" * 7]
    for variant in labels:
        results = [done[f"{variant}/seed{s}"] for s in seeds if f"{variant}/seed{s}" in done]
        if not results:
            continue
        med = {key: statistics.median(r[key] for r in results)
               for key in ("first_distance_m", "best_distance_m", "seed_trials")}
        rows.append(f"| {variant} | {len(results)} | {_median([r['to_1cm'] for r in results])} | "
                    f"{_median([r['to_3mm'] for r in results])} | {1000 * med['first_distance_m']:.1f} | "
                    f"{1000 * med['best_distance_m']:.1f} | {med['seed_trials']:g} |")
    walks = {k: v for k, v in done.items() if k.startswith("walking/")}
    lines = ["## New bowl, 2-6 cm from three earlier bowls", "", *rows, ""]
    if walks:
        n = len(config["contextual"]["walking_bowls"])
        lines += ["## Walking bowl: executions to 1 cm per position", "",
                  "| seed | " + " | ".join(f"position {k + 1}" for k in range(n)) + " |", "|" + "---|" * (n + 1)]
        lines += [f"| {name.split('seed')[1]} | " + " | ".join([str(r["to_1cm"] or "> budget") for r in results]
                                                                + ["not run"] * (n - len(results))) + " |"
                  for name, results in sorted(walks.items())]
    table = "\n".join(lines)
    (out / "results.md").write_text(table + "\n")

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), sharey=True)
    for ax, key, label in ((axes[0], "to_1cm", "1 cm"), (axes[1], "to_3mm", "3 mm")):
        for i, variant in enumerate(labels):
            results = [done[f"{variant}/seed{s}"] for s in seeds if f"{variant}/seed{s}" in done]
            jitter = [i + 0.25 * (k / max(len(results) - 1, 1) - 0.5) for k in range(len(results))]
            for r, y in zip(results, jitter):
                reached = r[key] is not None
                ax.scatter(r[key] if reached else r["executions"] + 1, y, s=22, color=f"C{i}",
                           marker="o" if reached else "x")
        ax.set_yticks(range(len(labels)), labels)
        ax.set_xlabel(f"executions to {label} (x: not reached in the run's executions)")
    fig.suptitle("A new bowl 2-6 cm from three earlier ones: one point per seed")
    fig.tight_layout()
    fig.savefig(out / "contextual_new_bowl.png", dpi=120)
    plt.close(fig)
    if walks:
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for name, results in sorted(walks.items()):
            limit = lambda k: config["contextual"]["warm_executions" if k else "scratch_executions"]
            ax.plot(range(1, len(results) + 1), [r["to_1cm"] or limit(k) + 1 for k, r in enumerate(results)],
                    marker="o", label=name.replace("walking/", ""))
            missed = [(k + 1, limit(k) + 1) for k, r in enumerate(results) if r["to_1cm"] is None]
            if missed:
                ax.scatter(*zip(*missed), marker="x", s=60, color="black", zorder=3)
        ax.set_xlabel("bowl position (each warm-started from all before it)")
        ax.set_ylabel("executions to 1 cm (x: not reached)")
        ax.set_title("The walking bowl")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "contextual_walking.png", dpi=120)
        plt.close(fig)
    return table


def main() -> None:
    path, rest = config_arguments("[--report-only]")
    only = "--report-only" in rest
    config = load_config(path, [a for a in rest if a != "--report-only"], sections=SECTION)
    out = Path(config["output"]["dir"])
    print(report(config, out, finished(config, out) if only else run_all(config, out)))


if __name__ == "__main__":
    run_script(main)
