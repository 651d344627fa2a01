"""Search rollouts to reach 1 cm on PointReachTask, 50 demos, 10 seeds, MI-GPLVM vs GPLVM.

    python benchmarks/point_reach_seeds.py [--seeds 10] [--budget 30]
"""

import argparse
import statistics

from torchlatent import run_latent_bo
from torchlatent.tasks import PointReachTask


def search_rollouts_to(history, threshold=0.01):
    search = [r for r in history.records if r.phase == "search"]
    return next((i + 1 for i, r in enumerate(search) if r.info["distance_m"] < threshold), None)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budget", type=int, default=30)
    args = parser.parse_args()
    for weighting in ("sqrt", "none"):
        hits = []
        for seed in range(args.seeds):
            task = PointReachTask()
            history = run_latent_bo(task, task.demonstrations(50, seed=seed), args.budget, weighting=weighting,
                                    seed=seed, progress=False)
            hits.append(search_rollouts_to(history))
        reached = [h for h in hits if h is not None]
        median = statistics.median([float("inf") if h is None else h for h in hits])
        print(f"weighting={weighting}: search rollouts to 1 cm per seed {hits}; "
              f"{len(reached)}/{args.seeds} within {args.budget}; median {median}")


if __name__ == "__main__":
    main()
