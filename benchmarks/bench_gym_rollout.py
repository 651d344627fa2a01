"""What one GymnasiumTask rollout costs: one episode alone, and per episode in a vector batch.

    python benchmarks/bench_gym_rollout.py [--repeats 20] [--q 4] [--fetch]

Envs: Reacher-v5 (50 steps, both modes) and PointMaze_OpenDense-v3 (horizon 100, both modes);
with ``--fetch`` also FetchReachDense-v4 (50 steps, both modes; needs a mujoco that builds it, <= 3.11),
trajectories = the shipped demonstrator's. Prints the median wall and CPU (process) time in ms of
``rollout`` (one episode: reset with the task's seed, T steps, the Rollout built) and, per
episode, of ``rollout_batch`` with q episodes in a SyncVectorEnv and in an AsyncVectorEnv (its
worker processes started before timing). CPU time is the fairer figure on a shared machine; the
async figure counts this process's CPU only.
"""

import argparse
import json
import statistics
import time

from torchlatent.tasks import GymnasiumTask

SETTINGS = [("Reacher-v5", "actions", {}), ("Reacher-v5", "targets", {}),
            ("PointMaze_OpenDense-v3", "actions", {"horizon": 100}),
            ("PointMaze_OpenDense-v3", "targets", {"horizon": 100})]


def timed(function, repeats: int) -> tuple[float, float]:
    """Median wall and CPU seconds of ``function()``."""
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        function()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--q", type=int, default=4)
    parser.add_argument("--fetch", action="store_true", help="also FetchReachDense-v4")
    args = parser.parse_args()
    results = []
    fetch = [("FetchReachDense-v4", mode, {}) for mode in ("actions", "targets")] if args.fetch else []
    for env, mode, options in SETTINGS + fetch:
        row = {"env": env, "mode": mode}
        for vectorization in ("sync", "async"):
            task = GymnasiumTask(env, mode=mode, vectorization=vectorization, **options)
            demos = list(task.demonstrations(n=args.q, seed=0))
            if vectorization == "sync":
                row["rollout_ms"] = [1000 * t for t in timed(lambda t=task, d=demos: t.rollout(d[0]), args.repeats)]
            task.rollout_batch(demos)  # builds the vector env (async: starts its processes)
            wall, cpu = timed(lambda t=task, d=demos: t.rollout_batch(d), args.repeats)
            row[f"batch_{vectorization}_ms_per_episode"] = [1000 * wall / args.q, 1000 * cpu / args.q]
            task.close()
        results.append(row)
        print(json.dumps(row))


if __name__ == "__main__":
    main()
