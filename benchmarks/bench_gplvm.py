"""GPLVM MAP fit: cost per objective evaluation, the capped fit, and the fit run to convergence.

    python benchmarks/bench_gplvm.py [--sizes 50 400] [--repeats 3] [--converge]

Targets: ProMP weights (N, D = 33) of N PointReach demonstrations, Q = 4, one torch thread.
Prints, per N: the median CPU time of one evaluation of the objective and its gradient (the
L-BFGS closure), the median CPU time of ``GPLVM(4).fit`` (capped at ``max_iter`` = 300), and with
``--converge`` one fit with ``max_iter`` = 20000: the evaluations until L-BFGS stopped on its
own tolerances, its CPU time, and how far the capped fit's loss (-log posterior / (N D)) is above
the converged one.
"""

import argparse
import statistics
import time

import torch

from torchlatent.models.gplvm import GPLVM
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask


def targets(n: int) -> torch.Tensor:
    task = PointReachTask()
    return DemoSet.from_task(task, task.demonstrations(n, seed=0)).weights


def cpu_time(fn) -> float:
    start = time.process_time()
    fn()
    return time.process_time() - start


def counted_fit(Y: torch.Tensor, max_iter: int) -> tuple[GPLVM, int, float]:
    """A fit, the number of objective evaluations it made, and its CPU time."""
    gplvm, calls = GPLVM(4, max_iter=max_iter), [0]
    objective = gplvm.log_posterior

    def counting():
        calls[0] += 1
        return objective()

    gplvm.log_posterior = counting
    seconds = cpu_time(lambda: gplvm.fit(Y))
    del gplvm.log_posterior
    return gplvm, calls[0], seconds


def loss(gplvm: GPLVM) -> float:
    with torch.no_grad():
        return -gplvm.log_posterior().item() / gplvm.train_targets.numel()


def evaluation_time(gplvm: GPLVM, repeats: int = 20) -> float:
    gplvm.train()

    def evaluate():
        gplvm.zero_grad()
        (-gplvm.log_posterior() / gplvm.train_targets.numel()).backward()

    evaluate()
    return statistics.median(cpu_time(evaluate) for _ in range(repeats))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", nargs="+", type=int, default=[50, 400])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--converge", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for n in args.sizes:
        Y = targets(n)
        fits = [counted_fit(Y, 300) for _ in range(args.repeats)]
        capped, evaluations, _ = fits[0]
        line = (f"N={n} D={Y.shape[1]}: evaluation {1000 * evaluation_time(capped):.2f} ms; capped fit "
                f"{statistics.median(f[2] for f in fits):.2f} s ({evaluations} evaluations, loss {loss(capped):.6f})")
        if args.converge:
            converged, evaluations, seconds = counted_fit(Y, 20000)
            line += (f"; converged fit {seconds:.1f} s ({evaluations} evaluations, loss {loss(converged):.6f}, "
                     f"capped fit {loss(capped) - loss(converged):.2e} above)")
        print(line, flush=True)


if __name__ == "__main__":
    main()
