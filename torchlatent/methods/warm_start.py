"""Warm start: what a method is given of earlier runs at other contexts, and the policy for it.

Earlier runs' executed weights, rewards and contexts (read by
:func:`torchlatent.study.earlier_runs.read_earlier_runs`) are mapped into the new method's
search space (the latent methods project them into their latent space) and enter a
:class:`torchlatent.bo.contextual.ContextualOptimizer` whose UCB is maximised at the new context.

The method protocol of warm start: a method that can use it sets ``supports_warm_start = True``
and implements ``warm_start(earlier: WarmStart)`` before its first ask; with zero earlier
rollouts and no first proposals it must leave the method exactly as it was.
:func:`torchlatent.methods.warm_start_method` refuses every other method.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

# Earlier runs stand in for the seed trials when the fitted context kernel correlates the new
# context with one of theirs at least this much (k_c = 0.5: 1.18 context lengthscales away).
RELEVANCE = 0.5


@dataclass
class WarmStart:
    """What a method is warm-started with.

    Attributes:
        weights: (M, D) executed ProMP weights of earlier runs' finished trials.
        rewards: (M,) their rewards; contexts: (M, C) the contexts they were executed in.
        context: (C,) the new run's context; context_scale: (C,) the length over which contexts
            share what is learned (the prior median of the context lengthscale), in context units.
        first: (K, D) weights to propose before anything else (e.g. the ProMP conditioned on the
            task's via-points for this context); K may be 0.
    """

    weights: torch.Tensor
    rewards: torch.Tensor
    contexts: torch.Tensor
    context: torch.Tensor
    context_scale: torch.Tensor
    first: torch.Tensor

    @property
    def n_rollouts(self) -> int:
        return self.weights.shape[0]



def check_greedy_batches(options: dict) -> None:
    """ValueError unless ``options["batch_acquisition"]`` is ``"greedy"``: the contextual
    surrogate of a warm start builds its batches greedily only."""
    if options["batch_acquisition"] != "greedy":
        raise ValueError(f"batch_acquisition={options['batch_acquisition']!r} does not combine with a "
                         "warm start from earlier runs (its contextual surrogate batches greedily)")

