"""Why the hybrid's full arm is slow on a TUNING problem: how well its surrogate ranks the points
around the incumbent, and what a random local search without a surrogate reaches.

    python experiments/full_arm_diagnosis.py ranking [--problem RT] [--seeds 100-103]
    python experiments/full_arm_diagnosis.py es [--problem RT] [--seeds 100-111] [--sigma 0.3]
        [--out experiments/results/full_arm_diagnosis.jsonl]
    python experiments/full_arm_diagnosis.py dfo [--problem RT] [--seeds 100-111] [--dims 6] [--radius 1.0]

``ranking`` runs mi-gplvm-hybrid (defaults) and, after n = 25, 40 and 55 executions, fits the full
arm's surrogate as the method does (SE-ARD GP over the weights in demo units on the demos' box,
-log(-R), 100 L-BFGS-B iterations) to the first n rollouts. It then draws 40 points uniformly from
a box of side L (unit-cube units of the demos' box: 0.2, and 0.05, about the trust region's side
late in a run) around the best of them, executes them, and reports the Spearman rank correlation
of the surrogate's posterior mean with their true -log(-R): 1 ranks them perfectly, 0 is chance.

``es`` is a (1+1)-evolution strategy with the 1/5th success rule (Rechenberg 1973: the step
grows by exp(0.8) on a success and shrinks by exp(-0.2) on a failure, which holds it where one
step in five succeeds) in the same demo units, from the best of n_seed demos drawn at random, for
the problem's budget: a local search with a step-size rule and no surrogate.

``dfo`` is the subspace search of ``full_search: dfo`` alone
(:class:`torchlatent.methods.subspace_dfo.SubspaceDFO`, quadratic models of the raw rewards in a
random ``--dims``-dimensional subspace, first radius ``--radius``, start points ``--start``
(``both`` or ``plus``), a new subspace through the best point when the radius collapses), from
the same start for the same budget. Each run appends one
line to --out.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

import torch
from hybrid_ablation import problem
from toolkit.script import run_script

from torchlatent import optimize
from torchlatent.bo import BayesianOptimizer
from torchlatent.methods.step_size import OneFifthStep
from torchlatent.methods.subspace_dfo import STARTS, SubspaceDFO
from torchlatent.primitives.demos import DemoSet

SIZES = (25, 40, 55)  # executions after which the surrogate is fitted
SIDES = (0.2, 0.05)  # box sides around the incumbent, unit-cube units of the demos' box
N_POINTS = 40


def spearman(a: torch.Tensor, b: torch.Tensor) -> float:
    """Spearman rank correlation of two (n,) tensors (no ties)."""
    ranks = torch.stack([a.argsort().argsort(), b.argsort().argsort()]).double()
    return float(torch.corrcoef(ranks)[0, 1])


class DemoUnits:
    """A problem's weights in demo units, u = (w - mean_w) / s_w, and the executed distance of u."""

    def __init__(self, task, demos):
        self.task, self.data = task, DemoSet.from_task(task, demos)
        W = self.data.weights
        self.mean, self.std = W.mean(0), W.std(0)
        U = self.of(W)
        self.box = torch.stack([U.min(0).values, U.max(0).values])
        self.demo_points = U

    def of(self, W: torch.Tensor) -> torch.Tensor:
        return (W - self.mean) / self.std

    def distance(self, u: torch.Tensor) -> float:
        path = self.data.promp.trajectory(self.mean + self.std * u, self.data.n_steps)
        return self.task.rollout(path).info["distance_m"]


def ranking(name: str, seeds, out: Path) -> None:
    task, demos, n_seed, budget, options = problem(name)
    units = DemoUnits(task, demos)
    width = units.box[1] - units.box[0]
    for seed in seeds:
        history = optimize(task, demos, method="mi-gplvm-hybrid", budget=budget, n_seed=n_seed, seed=seed,
                           progress=False, **options)
        U = units.of(torch.stack([r.weights for r in history.records]))
        target = -torch.log(-history.rewards)
        generator = torch.Generator().manual_seed(seed)
        for n in SIZES:
            surrogate = BayesianOptimizer(units.box, fit_maxiter=100)
            surrogate.observe(U[:n], target[:n])
            incumbent = U[:n][target[:n].argmax()]
            for side in SIDES:
                X = incumbent + width * side * (torch.rand(N_POINTS, U.shape[1], generator=generator) - 0.5)
                truth = torch.tensor([-2 * math.log(units.distance(x)) for x in X])
                entry = {"kind": "ranking", "problem": name, "seed": seed, "n": n, "side": side,
                         "spearman": spearman(surrogate.predict(X)[0], truth)}
                _append(out, entry)
    rows = [e for e in _read(out) if e["kind"] == "ranking" and e["problem"] == name]
    for n in SIZES:
        for side in SIDES:
            values = [e["spearman"] for e in rows if e["n"] == n and e["side"] == side]
            print(f"{name} n={n} side={side}: median Spearman {statistics.median(values):.2f} ({len(values)} runs)")


def _random_demos(units: DemoUnits, n: int, seed: int):
    """The run's generator (seeded by ``seed``), n demos drawn with it (n, D) and their distances."""
    generator = torch.Generator().manual_seed(seed)
    start = units.demo_points[torch.randperm(units.demo_points.shape[0], generator=generator)[:n]]
    return generator, start, [units.distance(u) for u in start]


def evolution_strategy(name: str, seeds, sigma0: float, out: Path) -> None:
    task, demos, n_seed, budget, _ = problem(name)
    units = DemoUnits(task, demos)
    for seed in seeds:
        generator, start, distances = _random_demos(units, n_seed, seed)
        x, best, step = start[int(torch.tensor(distances).argmin())].clone(), min(distances), OneFifthStep(sigma0)
        for _ in range(budget):
            y = x + step.sigma * torch.randn(x.shape[0], generator=generator, dtype=x.dtype)
            distances.append(units.distance(y))
            step.update(distances[-1] < best)  # no restart: the reference runs on one scale
            if distances[-1] < best:
                x, best = y, distances[-1]
        _append(out, {"kind": "es", "problem": name, "seed": seed, "sigma0": sigma0, "distances": distances,
                      "best_mm": 1000 * best})
    rows = [e for e in _read(out) if e["kind"] == "es" and e["problem"] == name and e["sigma0"] == sigma0]
    best = [e["best_mm"] for e in rows]
    print(f"{name} (1+1)-ES sigma0={sigma0}: median best {statistics.median(best):.2f} mm, "
          f"{sum(b < 1 for b in best)}/{len(best)} within 1 mm")


def subspace_search(name: str, seeds, dims: int, radius: float, start_points: str, out: Path) -> None:
    task, demos, n_seed, budget, _ = problem(name)
    units = DemoUnits(task, demos)
    for seed in seeds:
        _, start, distances = _random_demos(units, n_seed, seed)
        first = int(torch.tensor(distances).argmin())
        search = SubspaceDFO(start[first], -distances[first] ** 2, dims, radius, seed=seed, start=start_points)
        restarts = 0
        for _ in range(budget):
            u, _ = search.ask()
            distances.append(units.distance(u))
            search.tell(u, -distances[-1] ** 2, planned=True)  # Eq. 18's reward
            if search.expired:
                restarts += 1
                search = SubspaceDFO(search.point(search.centre), float(search.R.max()), dims, radius,
                                     seed=seed + 1000 * restarts, start=start_points)
        _append(out, {"kind": "dfo", "problem": name, "seed": seed, "dims": dims, "radius": radius,
                      "start": start_points, "distances": distances, "best_mm": 1000 * min(distances),
                      "restarts": restarts})
    rows = [e for e in _read(out) if e["kind"] == "dfo" and e["problem"] == name and e["dims"] == dims
            and e["radius"] == radius and e.get("start", "both") == start_points]
    best = [e["best_mm"] for e in rows]
    print(f"{name} subspace search dims={dims} radius={radius} start={start_points}: "
          f"median best {statistics.median(best):.3f} mm, "
          f"{sum(b < 1 for b in best)}/{len(best)} within 1 mm")


def _append(out: Path, entry: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("a") as f:
        f.write(json.dumps(entry) + "\n")


def _read(out: Path) -> list[dict]:
    return [json.loads(line) for line in out.read_text().splitlines()]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("what", choices=("ranking", "es", "dfo"))
    parser.add_argument("--problem", default="RT")
    parser.add_argument("--seeds", default="100-103")
    parser.add_argument("--sigma", type=float, default=0.3, help="es: first step, demo units")
    parser.add_argument("--dims", type=int, default=6, help="dfo: the subspace's dimension")
    parser.add_argument("--radius", type=float, default=1.0, help="dfo: the first radius, demo units")
    parser.add_argument("--start", choices=STARTS, default="both", help="dfo: the start points")
    parser.add_argument("--out", type=Path, default=Path("experiments/results/full_arm_diagnosis.jsonl"))
    args = parser.parse_args()
    first, _, last = args.seeds.partition("-")
    seeds = range(int(first), int(last or first) + 1)
    if args.what == "ranking":
        ranking(args.problem, seeds, args.out)
    elif args.what == "es":
        evolution_strategy(args.problem, seeds, args.sigma, args.out)
    else:
        subspace_search(args.problem, seeds, args.dims, args.radius, args.start, args.out)


if __name__ == "__main__":
    run_script(main)
