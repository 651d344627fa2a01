"""Designs and parts of mi-gplvm-hybrid on the TUNING problems only (never the leaderboard's).

    python experiments/hybrid_ablation.py [--problems T1,T2,T3,RT,FT] [--seeds 100-102]
        [--variants handover,grow,...] [--out experiments/results/hybrid_ablation.json]

Tuning problems (leaderboard.yaml's header): via-point T1 wave (8 demos, seed 201, phase 0.45,
5 mm), T2 hook (6, 202, 0.60, 7 mm), T3 arc (10, 203, 0.65, 3 mm), 3 seed + 27 search at
latent_dim 2; RT PointReachTask target (0.47, 0.03, -0.042), 10 seed + 50 search; FT feeding bowl
[0.578, 0.022, 0.02], 10 seed + 90 search. Each (problem, variant, seed) appends one line to the
--out file as it ends (a finished line is not run again), so the script resumes.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path

from toolkit.script import run_script

from torchlatent import optimize
from torchlatent.tasks import FeedingTask, PointReachTask, ViaPointTask

VIA = {"T1": ("wave", 8, 201, 0.45, 0.005), "T2": ("hook", 6, 202, 0.60, 0.007), "T3": ("arc", 10, 203, 0.65, 0.003)}
# Every variant spells out the options it was measured with (the defaults changed since).
CONVERGED = {"full_fit_maxiter": 0}  # the full arm's fits to convergence, as every variant before the fit100 ones
RANDOM_SEEDS = {"seed_trials": "random"}  # the seed trials of every variant before the -best ones
GP = {"full_search": "gp", "stall": 5, **RANDOM_SEEDS}  # the full arm and stall rule of every variant before dfo
DFO = {"full_search": "dfo", "full_start": "both", **RANDOM_SEEDS}  # the start of every dfo variant before -plus
HANDOVER = {"design": "handover", "full_margin": 1.0, "full_length_init": 0.4, **CONVERGED, **GP}
SWITCH = {"design": "portfolio", "allocation": "switch", "full_margin": 1.0, **CONVERGED, **GP}
THOMPSON = {"design": "portfolio", "allocation": "thompson", "full_margin": 0.0, "full_expand": 0.0, "full_prior": 0,
            **CONVERGED, **GP}
VARIANTS = {
    "handover": HANDOVER,
    "handover-m0.5-L0.2": {**HANDOVER, "full_margin": 0.5, "full_length_init": 0.2},
    "grow": {"design": "grow", **CONVERGED, **GP},
    "latent-only": {**HANDOVER, "stall": 1000},  # no hand-over: mi-gplvm-adaptive's search
    "handover-stall3": {**HANDOVER, "stall": 3},
    "handover-stall8": {**HANDOVER, "stall": 8},
    "handover-L0.2": {**HANDOVER, "full_length_init": 0.2},
    "grow-dims8": {"design": "grow", "grow_dims": 8, **CONVERGED, **GP},
    "portfolio-s1": {**SWITCH, "stall": 1},
    "portfolio-s2": {**SWITCH, "stall": 2},
    "portfolio-m0.5-L1.6": {**SWITCH, "stall": 1, "full_margin": 0.5, "full_length_init": 1.6},
    "portfolio-m0-L1.6": {**SWITCH, "stall": 1, "full_margin": 0.0, "full_length_init": 1.6},
    "portfolio-m0": {**SWITCH, "stall": 1, "full_margin": 0.0},
    "portfolio-m0-raw": {**SWITCH, "stall": 1, "full_margin": 0.0, "reward_transform": "none"},
    "portfolio-m0-ts": THOMPSON,  # the default design, with the full arm's fits to convergence
    "portfolio-m0.5-ts": {**THOMPSON, "full_margin": 0.5},
    "portfolio-m0-ts-x0.5": {**THOMPSON, "full_expand": 0.5},  # the domain grows where the incumbent presses
    "portfolio-m0-ts-x1": {**THOMPSON, "full_expand": 1.0},
    "portfolio-m0-ts-p3": {**THOMPSON, "full_prior": 3},  # the latent arm first: full arm's prior Beta(1, 4)
    "portfolio-m0-ts-floor1": {**THOMPSON, "mi_floor": 1.0},  # the latent arm's GPLVM unweighted (MI floored at 1)
    "portfolio-m0-ts-L0.8": {**THOMPSON, "full_length_init": 0.8},  # the full arm's first trust region twice as wide
    "portfolio-m0-ts-fit100": {**THOMPSON, "full_fit_maxiter": 100},  # full-arm GP fits stop at 100 L-BFGS-B iterations
    "portfolio-m0-ts-fit200": {**THOMPSON, "full_fit_maxiter": 200},
    "portfolio-m0-ts-fit30": {**THOMPSON, "full_fit_maxiter": 30},
    "portfolio-m0-ts-fit10": {**THOMPSON, "full_fit_maxiter": 10},
    "portfolio-m0-ts-fit100-x0.5": {**THOMPSON, "full_fit_maxiter": 100, "full_expand": 0.5},
    # the full arm's kernel: SE-ARD plus a term on the demos' principal directions
    "portfolio-m0-ts-fit100-sub": {**THOMPSON, "full_fit_maxiter": 100, "full_kernel": "subspace"},
    "portfolio-m0-ts-fit100-raw": {**THOMPSON, "full_fit_maxiter": 100, "reward_transform": "none"},
    "portfolio-m0-ts-fit100-L1.6": {**THOMPSON, "full_fit_maxiter": 100, "full_length_init": 1.6},
    # the full arm a (1+1)-ES with the 1/5th success rule instead of GP-UCB in a trust region
    "portfolio-m0-ts-es": {**THOMPSON, "full_search": "es"},
    # the full arm quadratic-model trust-region steps in a random subspace of 6 or 8 dimensions
    "portfolio-m0-ts-dfo6": {**THOMPSON, **DFO, "full_dims": 6},
    "portfolio-m0-ts-dfo8": {**THOMPSON, **DFO, "full_dims": 8},
    "handover-dfo6-s2": {"design": "handover", "stall": 2, **DFO, "full_dims": 6},
    "handover-dfo6-s5": {"design": "handover", "stall": 5, **DFO, "full_dims": 6},
    # the same after the review's fixes (start points around the first centre; one planned point)
    "handover-dfo6-s2-r": {"design": "handover", "stall": 2, **DFO, "full_dims": 6},
    # the subspace's first latent_dim directions the demos' principal ones
    "handover-dfo6-s2-demos": {"design": "handover", "stall": 2, **DFO, "full_dims": 6,
                               "full_basis": "demos"},
    "handover-dfo7-s2-demos": {"design": "handover", "stall": 2, **DFO, "full_dims": 7,
                               "full_basis": "demos"},
    "handover-dfo8-s2-demos": {"design": "handover", "stall": 2, **DFO, "full_dims": 8,
                               "full_basis": "demos"},
    # start points on one side of the first centre only (k instead of 2 k)
    "handover-dfo6-s2-plus": {"design": "handover", "stall": 2, **DFO, "full_dims": 6,
                              "full_start": "plus"},
    "handover-dfo8-s2-plus": {"design": "handover", "stall": 2, **DFO, "full_dims": 8,
                              "full_start": "plus"},
    "handover-dfo6-s2-plus-r0.5": {"design": "handover", "stall": 2, **DFO, "full_dims": 6, "full_start": "plus",
                                   "full_radius_init": 0.5},
    "handover-dfo6-s2-plus-r2": {"design": "handover", "stall": 2, **DFO, "full_dims": 6, "full_start": "plus",
                                 "full_radius_init": 2.0},
    "handover-dfo5-s2-plus": {"design": "handover", "stall": 2, **DFO, "full_dims": 5, "full_start": "plus"},
    "handover-dfo6-s1-plus": {"design": "handover", "stall": 1, **DFO, "full_dims": 6, "full_start": "plus"},
    # "handover-dfo6-s2-plus-observed" (commit af98f7b, its option removed again): full_basis observed
    # the seed trials the demos of highest reward
    "handover-dfo6-s2-plus-best": {"design": "handover", "stall": 2, **DFO, "full_dims": 6, "full_start": "plus",
                                   "seed_trials": "best"},  # the default since it was measured
    "latent-arm-only": {"design": "handover", "stall": 1000, **RANDOM_SEEDS},  # the ablation of the full arm
    # an earlier hand-over
    "handover-dfo6-s1": {"design": "handover", "stall": 1, **DFO, "full_dims": 6},
    "portfolio-m0-ts-fit100-sub-x0.5": {**THOMPSON, "full_fit_maxiter": 100, "full_kernel": "subspace",
                                        "full_expand": 0.5},
}
PEERS = ("bo-full", "mi-gplvm-adaptive", "reps", "turbo-full", "cmaes")  # run with their defaults as references


def problem(name: str):
    """(task, demos, n_seed, budget, options) of a tuning problem."""
    if name in VIA:
        shape, n, seed, phase, offset = VIA[name]
        task = ViaPointTask(shape=shape, n_demos=n, demo_seed=seed, via_phase=phase, via_offset=offset)
        return task, task.demonstrations(), 3, 27, {"latent_dim": 2}
    if name == "RT":
        return PointReachTask(target=(0.47, 0.03, -0.042)), PointReachTask().demonstrations(50, seed=0), 10, 50, {}
    if name == "FT":
        task = FeedingTask(bowl=[0.578, 0.022, 0.02])
        return task, task.load_demonstrations()[:50].double(), 10, 90, {}
    raise SystemExit(f"unknown problem {name!r}")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--problems", default="T1,T2,T3,RT")
    parser.add_argument("--seeds", default="100-102")
    parser.add_argument("--variants", default="handover,grow,latent-only")
    parser.add_argument("--out", type=Path, default=Path("experiments/results/hybrid_ablation.jsonl"))
    args = parser.parse_args()
    first, _, last = args.seeds.partition("-")
    seeds = range(int(first), int(last or first) + 1)
    done = set()
    if args.out.exists():
        done = {(e["problem"], e["variant"], e["seed"]) for e in map(json.loads, args.out.read_text().splitlines())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for name in args.problems.split(","):
        task, demos, n_seed, budget, options = problem(name)
        for variant in args.variants.split(","):
            for seed in seeds:
                if (name, variant, seed) in done:
                    continue
                start = time.time()
                if variant in PEERS:
                    method, chosen = variant, {k: v for k, v in options.items() if variant.startswith("mi-gplvm")}
                else:
                    method, chosen = "mi-gplvm-hybrid", {**options, **VARIANTS[variant]}
                history = optimize(task, demos, method=method, budget=budget, n_seed=n_seed, seed=seed,
                                   progress=False, **chosen)
                d = [r.info["distance_m"] for r in history.records]
                entry = {"problem": name, "variant": variant, "seed": seed, "distances": d,
                         "best_mm": 1000 * min(d), "wall_s": time.time() - start}
                with args.out.open("a") as f:
                    f.write(json.dumps(entry) + "\n")
                print(name, variant, seed, f"{entry['best_mm']:.3f} mm", f"{entry['wall_s']:.0f} s", flush=True)
    entries = [json.loads(line) for line in args.out.read_text().splitlines()]
    print("| problem | variant | runs | median best (mm) | median executions to 1 mm / 1 cm |")
    print("|---|---|---|---|---|")
    for key in sorted({(e["problem"], e["variant"]) for e in entries}):
        rows = [e for e in entries if (e["problem"], e["variant"]) == key]
        goal = 0.01 if key[0] == "FT" else 0.001
        to = [next((i + 1 for i, v in enumerate(min(r["distances"][:k + 1]) for k in range(len(r["distances"])))
                    if v < goal), math.inf) for r in rows]
        print(f"| {key[0]} | {key[1]} | {len(rows)} | {statistics.median(r['best_mm'] for r in rows):.3f} | "
              f"{statistics.median(to):g} |")


if __name__ == "__main__":
    run_script(main)
