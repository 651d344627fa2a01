"""CMA-ES on ProMP weights (Hansen's ``cma`` package), started at the demonstrations."""

from __future__ import annotations

import cma
import numpy as np
import torch

from .._checks import DTYPE, check_positive_int
from ..history import History
from ..rollouts import Callback, DemoSet, RolloutRecorder
from ..runtime import seeded, torch_threads
from ..task import Task


def run_cmaes(task: Task, demos, budget: int, sigma: float = 1.0, popsize: int = 0, seed: int = 0,
              n_basis: int = 11, callback: Callback | None = None, progress: bool = True) -> History:
    """CMA-ES from the demos' mean weights, coordinate scales = the demos' weight std.

    Args:
        sigma: initial step size in units of the demos' per-weight standard deviation.
        popsize: population per generation; 0 takes pycma's default 4 + 3 ln D (14 at D = 33).
    """
    budget = check_positive_int(budget, "budget")
    with torch_threads(), seeded(seed):
        data = DemoSet.from_task(task, demos, n_basis)
        history = History(data.rewards)
        execute = RolloutRecorder(task, data.promp, data.n_steps, history, budget, callback, progress)
        stds = data.weights.std(0).clamp_min(1e-6).numpy()
        options = {"CMA_stds": stds, "seed": seed + 1, "verbose": -9}
        if popsize:
            options["popsize"] = check_positive_int(popsize, "popsize", minimum=2)
        es = cma.CMAEvolutionStrategy(data.promp.mu_w.numpy(), float(sigma), options)
        while len(history.records) < budget:
            candidates = es.ask()
            n = min(len(candidates), budget - len(history.records))
            points = [torch.from_numpy(x).to(DTYPE) for x in candidates[:n]]
            rewards = [execute(w, w, "search").reward for w in points]
            if n == len(candidates):
                es.tell(candidates, list(-np.asarray(rewards)))
        execute.close()
    return history
