"""How the torch thread count affects the loop's small linear algebra on this machine.

    python benchmarks/bench_threads.py

Times, for 1 and 2 torch threads: 2000 Choleskys of a 50 x 50 SE kernel matrix, one MIGPLVM fit
(N = 50, D = 33, Q = 4) and one latent BO iteration at 100 observations. Medians of 5 runs.
"""

import statistics
import time

import torch
from bench_loop import setting, torchlatent_iteration

from torchlatent import MIGPLVM


def cholesky_loop():
    x = torch.rand(50, 4, dtype=torch.float64)
    K = torch.exp(-0.5 * torch.cdist(x, x) ** 2) + 1e-3 * torch.eye(50, dtype=torch.float64)
    start = time.perf_counter()
    for _ in range(2000):
        torch.linalg.cholesky(K)
    return time.perf_counter() - start


def gplvm_fit(model):
    start = time.perf_counter()
    MIGPLVM(latent_dim=4).fit(model.weights, model.gplvm.train_targets[:, 0])
    return time.perf_counter() - start


def main():
    model, X, R = setting()
    for threads in (1, 2):
        torch.set_num_threads(threads)
        rows = {name: statistics.median(fn() for _ in range(5)) for name, fn in [
            ("2000 Choleskys 50x50", cholesky_loop),
            ("MIGPLVM fit", lambda: gplvm_fit(model)),
            ("latent BO iteration", lambda: torchlatent_iteration(model, X, R)),
        ]}
        print(f"threads={threads}: " + ", ".join(f"{k} {v:.3f} s" for k, v in rows.items()))


if __name__ == "__main__":
    main()
