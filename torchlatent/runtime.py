"""Run-time settings that make runs fast and repeatable on small CPUs."""

from __future__ import annotations

import contextlib

import torch

# Small GP kernels and Choleskys (N <= a few hundred) run many times faster on one thread than
# on two on a 2-core machine (see BENCHMARKS.md), so the loop runs single-threaded by default.
DEFAULT_THREADS = 1


@contextlib.contextmanager
def torch_threads(n_threads: int | None = DEFAULT_THREADS):
    """Run the body with ``torch.set_num_threads(n_threads)``; None leaves torch as it is."""
    previous = torch.get_num_threads()
    if n_threads is not None:
        torch.set_num_threads(n_threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@contextlib.contextmanager
def seeded(seed: int):
    """Seed torch's global RNG inside the body and restore the caller's RNG state after it."""
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        yield
