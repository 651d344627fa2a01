"""A batch of rollouts at once: in worker processes, or by the task's own ``rollout_batch``.

:class:`RolloutPool` starts ``workers`` processes, each with its own copy of the task (pickled
once per worker: one MuJoCo model each for the feeding task), and executes a batch of
trajectories on them. Results come back in the order of the trajectories, so which worker ran
which rollout never shows. The task's ``rollout`` must depend on the trajectory only (a task
drawing its own noise would draw it per worker).

Workers come from multiprocessing's forkserver where the platform has one (else spawn): one
server process, started fresh, imports torch, MuJoCo and torchlatent's tasks once (nothing
computed, so no thread pool is forked), and every worker of every pool of this process forks
from it. Only the first pool pays those imports (~4 s), and once rather than once per worker.
A task from another module (a user's) is imported by each worker when it unpickles the task,
as with spawn; a task defined in a script makes each worker import the script as its main
module, so a script that starts a pool must do so under ``if __name__ == "__main__":``.

    >>> with RolloutPool(FeedingTask(), workers=2) as pool:
    ...     outcomes = pool.rollout_batch([trajectory_a, trajectory_b])   # Rollout or exception each
"""

from __future__ import annotations

import functools
import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import torch

from torchlatent._checks import check_positive_int

_TASK = None  # the worker process's copy of the task


class RolloutPool:
    """``workers`` processes executing ``task.rollout``; started at construction.

    Args:
        task: a picklable task (``rollout(trajectory) -> Rollout``).
        workers: number of processes (>= 1).
        threads: torch threads in each worker (default: the caller's current number).

    Raises:
        ValueError: ``workers`` < 1, or a task that cannot be pickled.
    """

    def __init__(self, task, workers: int, threads: int | None = None):
        self.workers = check_positive_int(workers, "workers")
        try:
            payload = pickle.dumps(task)
        except (pickle.PicklingError, TypeError, AttributeError) as err:
            raise ValueError(f"task must be picklable to run its rollouts in worker processes ({err})") from None
        threads = torch.get_num_threads() if threads is None else check_positive_int(threads, "threads")
        self._pool = ProcessPoolExecutor(self.workers, mp_context=_worker_context(),
                                         initializer=_start_worker, initargs=(payload, threads))
        for _ in range(self.workers):  # the pool spawns a process per submit while none is idle: all start now
            self._pool.submit(_ready)

    def rollout_batch(self, trajectories) -> list:
        """Execute (T, r) trajectories in parallel; one entry per trajectory, in their order: the
        :class:`torchlatent.Rollout`, or the exception its rollout raised.

        Raises:
            RuntimeError: a worker process died (the pool cannot go on).
        """
        futures = [self._pool.submit(_rollout, trajectory) for trajectory in trajectories]
        outcomes = []
        for future in futures:
            error = future.exception()
            if isinstance(error, BrokenProcessPool):
                raise RuntimeError(f"a rollout worker process died ({error})") from error
            outcomes.append(future.result() if error is None else error)
        return outcomes

    def close(self) -> None:
        """Stop the worker processes (pending rollouts are cancelled)."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> "RolloutPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@functools.cache
def _worker_context():
    """The forkserver context, its preloads set once (they apply when its server starts); spawn
    where there is no forkserver. Only modules that compute nothing at import are preloaded: a
    thread pool started in the server would deadlock the workers forked from it."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["torchlatent.study.parallel", "torchlatent.tasks"])
    return context


def _start_worker(payload: bytes, threads: int) -> None:
    global _TASK
    torch.set_num_threads(threads)
    _TASK = pickle.loads(payload)


def _ready() -> bool:
    return True


def _rollout(trajectory):
    return _TASK.rollout(trajectory)
