"""IK of random reachable smooth paths on random arms and the shipped arms: accuracy, jumps, cost.

    python benchmarks/bench_ik.py [--arms 10] [--paths 20] [--points 60] [--threads 1]

Each path is FK of a smooth joint path inside the limits (torchlatent.testing.random_joint_path),
solved by Arm.ik from the rest posture. Prints, per arm and overall: the share of points within
0.1 mm and 1 mm, the worst miss, the largest joint step between consecutive solutions, the points
re-solved by path following, the FK + Jacobian passes (batched, any batch size) per path, and
the median and largest time per path.
"""

import argparse
import statistics
import tempfile
import time

import torch

from torchlatent.sim import Arm
from torchlatent.testing import random_joint_path, write_random_arm


def count_passes(arm: Arm) -> list:
    """Wrap the arm's FK passes so that each call adds one to the returned counter."""
    counter = [0]
    for name in ("position_then_jacobian", "pose_and_jacobian", "position_and_jacobian"):
        method = getattr(arm.kinematics, name)

        def counted(*args, _method=method, **kwargs):
            counter[0] += 1
            return _method(*args, **kwargs)

        setattr(arm.kinematics, name, counted)
    return counter


def evaluate(arm: Arm, n_paths: int, n_points: int, seed: int) -> dict:
    errors, steps, times, resolved, passes = [], [], [], 0, []
    counter = count_passes(arm)
    for k in range(n_paths):
        targets = arm.fk(random_joint_path(arm.joint_limits, n_points, seed=1000 * seed + k))
        start, before = time.perf_counter(), counter[0]
        result = arm.ik(targets)
        times.append(time.perf_counter() - start)
        passes.append(counter[0] - before)
        errors.append((arm.fk(result.q) - targets).norm(dim=-1))
        steps.append(result.step.max())
        resolved += int(result.resolved.sum())
    errors = torch.cat(errors)
    return {"points": errors.numel(), "within_0.1mm": int((errors <= 1e-4).sum()),
            "within_1mm": int((errors <= 1e-3).sum()), "worst_m": errors.max().item(),
            "max_step": max(s.item() for s in steps), "resolved": resolved, "times": times, "passes": passes}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--arms", type=int, default=10, help="random arms (seeds 0 .. arms-1)")
    parser.add_argument("--paths", type=int, default=20)
    parser.add_argument("--points", type=int, default=60)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    directory = tempfile.mkdtemp()
    arms = [(f"random{s}", lambda s=s: Arm.from_mjcf(*write_random_arm(directory, s)), s) for s in range(args.arms)]
    arms += [("wam", Arm.wam, 0), ("panda", Arm.panda, 0)]
    total = {"points": 0, "within_0.1mm": 0, "within_1mm": 0, "worst_m": 0.0, "max_step": 0.0, "resolved": 0,
             "times": [], "passes": []}
    for name, make, seed in arms:
        arm = make()
        m = evaluate(arm, args.paths, args.points, seed)
        print(f"{name} ({len(arm.joint_names)} joints): within 0.1 mm {m['within_0.1mm'] / m['points']:.2%}, "
              f"within 1 mm {m['within_1mm'] / m['points']:.2%}, worst {1000 * m['worst_m']:.3f} mm, "
              f"max step {m['max_step']:.3f}, re-solved {m['resolved']}/{m['points']}, "
              f"passes/path median {statistics.median(m['passes']):.0f} max {max(m['passes'])}, "
              f"ms/path median {1000 * statistics.median(m['times']):.0f} max {1000 * max(m['times']):.0f}", flush=True)
        for key in ("points", "within_0.1mm", "within_1mm", "resolved"):
            total[key] += m[key]
        total["worst_m"], total["max_step"] = max(total["worst_m"], m["worst_m"]), max(total["max_step"], m["max_step"])
        total["times"] += m["times"]
        total["passes"] += m["passes"]
    print(f"all: {total['points']} points, within 0.1 mm {total['within_0.1mm'] / total['points']:.3%}, within 1 mm "
          f"{total['within_1mm'] / total['points']:.3%}, worst {1000 * total['worst_m']:.3f} mm, max step "
          f"{total['max_step']:.3f} (bound 0.25), passes/path median {statistics.median(total['passes']):.0f}, "
          f"ms/path median {1000 * statistics.median(total['times']):.0f}")


if __name__ == "__main__":
    main()
