"""One iteration (ask + tell) of mi-gplvm-hybrid at a given number of observations, per stage.

    python benchmarks/bench_hybrid.py [--observations 100] [--repeats 5] [--design handover]
        [--options '{"surrogate_refit_every": 10}'] [--stages latent,full] [--profile 25]

PointReachTask (target 2 cm beyond the demos) with its 50 demos (D = 33, Q = 4); the method runs
``observations`` iterations (10 seed trials, then its own proposals; for the full stage with
stall=1, i.e. the hand-over at the first search step that does not improve), then ``repeats``
timed iterations, each one ask, one rollout and one tell. Prints the median wall and CPU (process)
time of an iteration per stage: on a shared machine the CPU time is the cost, the wall time
includes the wait. ``--profile K`` also prints the K functions of largest cumulative time over the
timed iterations (cProfile).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import statistics
import time

import torch

from torchlatent.methods import make_method
from torchlatent.primitives.promp import ProMP
from torchlatent.tasks import PointReachTask


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--observations", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--design", default="handover")
    parser.add_argument("--options", default="{}", help="JSON options of the method")
    parser.add_argument("--stages", default="latent,full")
    parser.add_argument("--profile", type=int, default=0, help="print this many functions of the timed profile")
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = PointReachTask(target=(0.5, 0.0, -0.042))
    demos = PointReachTask().demonstrations(50, seed=0)
    promp = ProMP(11)
    W = promp.fit(demos)
    R = torch.tensor([task.reward(d) for d in demos], dtype=torch.float64)
    for stage, options in (("latent", {"stall": 10_000}), ("full", {"stall": 1})):
        if stage not in args.stages.split(","):
            continue
        options = {**options, **json.loads(args.options)}
        method = make_method("mi-gplvm-hybrid", W, R, seed=0, n_seed=10, design=args.design, **options)
        times, cpu = [], []
        profile = cProfile.Profile()
        for k in range(args.observations + args.repeats):
            if k == args.observations and args.profile:
                profile.enable()
            start, start_cpu = time.perf_counter(), time.process_time()
            [p] = method.ask()
            reward = task.rollout(promp.trajectory(p.weights, demos.shape[1])).reward
            method.tell([p], [reward])
            if k >= args.observations:
                times.append(time.perf_counter() - start)
                cpu.append(time.process_time() - start_cpu)
        print(f"{stage} stage ({method.stage}, P={method.n_residual}): median iteration "
              f"{statistics.median(times):.3f} s wall, {statistics.median(cpu):.3f} s CPU over {len(times)} at "
              f"{args.observations} observations (max {max(times):.3f} s wall)", flush=True)
        if args.profile:
            profile.disable()
            pstats.Stats(profile).sort_stats("cumulative").print_stats(args.profile)


if __name__ == "__main__":
    main()
