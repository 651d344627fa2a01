"""Time and peak memory of mutual_information (binned / KSG, permutation-corrected) against N and D.

    python benchmarks/bench_mi.py [--repeats 3] [--threads 1] [--case binned-1000x33 ...]
                                  [--module path/to/mi.py]

Each case runs in a fresh subprocess: W (N, D) standard normal with its first two columns
informative, R = w_0 + w_1^2 + noise, the default 50 shuffles. Reported: median wall time and
median CPU time (process time: less sensitive to other load on the machine) of ``--repeats``
calls, and the peak resident memory the calls added to the process (ru_maxrss after the calls
less ru_maxrss before them). ``--module`` times another version of
the estimator, e.g. ``git show REV:torchlatent/mi.py > /tmp/mi_old.py``.
"""

import argparse
import json
import os
import subprocess
import sys

# name: (N, D, estimator, goal in s, goal in MB)
CASES = {
    "binned-1000x33": (1000, 33, "binned", None, None),
    "binned-5000x330": (5000, 330, "binned", 0.5, 200),
    "knn-1000x33": (1000, 33, "knn", None, None),
    "knn-5000x77": (5000, 77, "knn", 10.0, None),
}

CHILD = r"""
import importlib.util, json, resource, statistics, sys, time
import torch
n, dim, estimator, repeats, threads, module = json.loads(sys.argv[1])
torch.set_num_threads(threads)
if module:
    spec = importlib.util.spec_from_file_location("torchlatent._bench_mi", module)
    mi = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mi)
    mutual_information = mi.mutual_information
else:
    from torchlatent import mutual_information
g = torch.Generator().manual_seed(0)
W = torch.randn(n, dim, generator=g, dtype=torch.float64)
R = W[:, 0] + W[:, 1] ** 2 + 0.5 * torch.randn(n, generator=g, dtype=torch.float64)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
times, cpu = [], []
for _ in range(repeats):
    start, start_cpu = time.perf_counter(), time.process_time()
    M = mutual_information(W, R, estimator=estimator, correction="permutation")
    times.append(time.perf_counter() - start)
    cpu.append(time.process_time() - start_cpu)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"times": times, "median": statistics.median(times), "cpu": statistics.median(cpu),
                  "extra_mb": (peak - before) / 1024, "peak_mb": peak / 1024, "mi": M[:3].tolist()}))
"""


def run_case(n, dim, estimator, repeats, threads, module):
    args = json.dumps([n, dim, estimator, repeats, threads, module])
    out = subprocess.run([sys.executable, "-c", CHILD, args], check=True, capture_output=True, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)})
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--case", action="append", choices=list(CASES), help="default: all")
    parser.add_argument("--module", default=None, help="path of another mi.py to time instead")
    args = parser.parse_args()
    module = os.path.abspath(args.module) if args.module else None
    default = 'torchlatent.relevance.mi'
    print(f"threads={args.threads} repeats={args.repeats} n_permutations=50 module={module or default}")
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    print("| estimator + permutation | N | D | median wall time | runs | median CPU time | added peak RSS | goal |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.case or CASES:
        n, dim, estimator, goal_s, goal_mb = CASES[name]
        result = run_case(n, dim, estimator, args.repeats, args.threads, module)
        runs = ", ".join(f"{t:.3g}" for t in result["times"])
        goal = " and ".join(g for g in (goal_s and f"< {goal_s:g} s", goal_mb and f"< {goal_mb} MB") if g) or "-"
        met = "" if goal == "-" else (" (met)" if (goal_s is None or result["median"] < goal_s)
                                     and (goal_mb is None or result["extra_mb"] < goal_mb) else " (missed)")
        print(f"| {estimator} | {n} | {dim} | {result['median']:.3g} s | {runs} | {result['cpu']:.3g} s "
              f"| {result['extra_mb']:.0f} MB | {goal}{met} |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
