"""One feeding-task rollout (IK + MuJoCo execution + FK) vs bare MuJoCo stepping.

    python benchmarks/bench_rollout.py [--repeats 20] [--threads 1]

The rollout executes a shipped 3 s demonstration (150 samples, 1500 steps at 2 ms); the bare
reference is mj_step called as many times on the same model. Prints medians and their ratio.
"""

import argparse
import statistics
import time

import mujoco
import torch

from torchlatent.tasks import FeedingTask


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    task = FeedingTask()
    demo = task.load_demonstrations()[0]
    n_steps = int(round(task.duration / task.model.opt.timestep))
    data = mujoco.MjData(task.model)
    rollout, bare, ik = [], [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        task.rollout(demo)
        rollout.append(time.perf_counter() - start)
        start = time.perf_counter()
        task.joint_path(demo)
        ik.append(time.perf_counter() - start)
        mujoco.mj_resetData(task.model, data)
        start = time.perf_counter()
        for _ in range(n_steps):
            mujoco.mj_step(task.model, data)
        bare.append(time.perf_counter() - start)
    m_roll, m_bare = statistics.median(rollout), statistics.median(bare)
    print(f"threads={args.threads} repeats={args.repeats} sim steps={n_steps}")
    m_ik = statistics.median(ik)
    print(f"rollout (IK + execution + FK): median {1000 * m_roll:.1f} ms (of which IK {1000 * m_ik:.1f} ms)")
    print(f"bare mj_step x {n_steps}: median {1000 * m_bare:.1f} ms")
    print(f"ratio: {m_roll / m_bare:.1f}")


if __name__ == "__main__":
    main()
