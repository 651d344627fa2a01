"""One iteration of mi-gplvm-adaptive at 100 observations: ask + tell, with and without a refit.

    python benchmarks/bench_adaptive.py [--repeats 5] [--options '{"explore": "full"}']

Setting: 50 PointReach demos, Q = 4, D = 33, the method's defaults (refit every 10 tells). The 10
seed proposals are told as usual; 90 more observations (decoded random points of the search box)
are added to the method's data as if told, followed by one refit, so that the timed iterations see
100 observations, 150 GPLVM rows. An iteration is ask() (surrogate fit, trust region, UCB) plus
tell() (the refit, when due). Prints the medians of wall and CPU (process) time of the plain
iteration, the refit iteration, and their mean over a cycle of k = 10 iterations. CPU time is the
fairer figure on a shared machine.
"""

import argparse
import json
import statistics
import time

import torch

from torchlatent import make_method
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask


def prepared(options: dict, n_obs: int = 100, seed: int = 0):
    task = PointReachTask()
    data = DemoSet.from_task(task, task.demonstrations(50, seed=0))
    method = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=seed, n_seed=10, **options)

    def reward(weights):
        return task.rollout(data.promp.trajectory(weights, data.n_steps)).reward

    proposals = method.ask(10)
    method.tell(proposals, [reward(p.weights) for p in proposals])
    g = torch.Generator().manual_seed(seed)
    box = method.box
    X = box[0] + (box[1] - box[0]) * torch.rand(n_obs - 10, box.shape[1], generator=g, dtype=torch.float64)
    W = method.decode(X)
    R = torch.tensor([reward(w) for w in W], dtype=torch.float64)
    method.obs_W, method.obs_R = torch.cat([method.obs_W, W]), torch.cat([method.obs_R, R])
    method.surrogate.observe(X, R)
    if method.options["refit_every"]:
        method.refit()
    return method, reward


def iteration(method, reward, refit: bool) -> tuple[float, float]:
    """(wall, cpu) seconds of one ask + tell; ``refit`` makes the tell the k-th since the last refit."""
    k = method.options["refit_every"]
    method.n_since_refit = k - 1 if refit else 0
    wall, cpu = time.perf_counter(), time.process_time()
    [p] = method.ask()
    r = reward(p.weights)  # the task is analytic: microseconds
    method.tell([p], [r])
    return time.perf_counter() - wall, time.process_time() - cpu


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--options", default="{}", help="JSON of method options")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    options = json.loads(args.options)
    plain, refit = [], []
    for repeat in range(args.repeats):
        method, reward = prepared(options, seed=repeat)
        plain.append(iteration(method, reward, refit=False))
        if method.options["refit_every"]:
            refit.append(iteration(method, reward, refit=True))
    k = method.options["refit_every"]
    for name, rows in [("iteration without refit", plain), ("iteration with refit", refit)]:
        if rows:
            print(f"{name}: wall {statistics.median(r[0] for r in rows):.3f} s, "
                  f"cpu {statistics.median(r[1] for r in rows):.3f} s")
    if refit:
        for index, name in [(0, "wall"), (1, "cpu")]:
            p = statistics.median(r[index] for r in plain)
            f = statistics.median(r[index] for r in refit)
            print(f"mean over a cycle of k = {k} iterations ({name}): {((k - 1) * p + f) / k:.3f} s")


if __name__ == "__main__":
    main()
