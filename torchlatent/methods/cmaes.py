"""CMA-ES on ProMP weights (Hansen's ``cma`` package), started at the demonstrations."""

from __future__ import annotations

import numpy as np
import torch

from torchlatent._checks import DTYPE
from torchlatent.methods.base import Method, Proposal
from torchlatent.methods.options import Option


class CMAES(Method):
    """CMA-ES from the demos' mean weights, coordinate scales = the demos' weight std.

    A generation is told to pycma once all its candidates are told. The state is the list of
    told generations: :meth:`load_state_dict` replays them into a new pycma instance (cheap:
    no rollouts). Every proposal has phase ``"search"``.

    Options: ``sigma`` (initial step size in units of the per-weight std), ``popsize``
    (0: pycma's default 4 + 3 ln D, 14 at D = 33).
    """

    name = "cmaes"
    OPTIONS = {
        "sigma": Option(1.0, "initial step size, in demo standard deviations", low=0.0, low_open=True),
        "popsize": Option(0, "population size (0: CMA-ES's default 4 + 3 ln D; else >= 2)", low=0),
    }

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        self._start()

    @classmethod
    def check_ranges(cls, options: dict) -> None:
        if options["popsize"] != 0 and options["popsize"] < 2:
            raise ValueError(f"option 'popsize' must be 0 (default) or >= 2, got {options['popsize']}")

    def _start(self) -> None:
        W = self.demo_weights
        options = {"CMA_stds": W.std(0).clamp_min(1e-6).numpy(), "seed": self.seed + 1, "verbose": -9}
        if self.options["popsize"]:
            options["popsize"] = self.options["popsize"]
        import cma  # on first use: the package takes seconds to import, and most runs use other methods

        self.es = cma.CMAEvolutionStrategy(W.mean(0).numpy(), self.options["sigma"], options)
        self.generation: list[np.ndarray] = []  # candidates of the current generation
        self.generation_rewards: list[float | None] = []
        self.n_issued = 0
        self.told_generations: list[torch.Tensor] = []  # rewards of each finished generation

    def _propose(self, n: int, pending: list[Proposal]):
        proposals = []
        for _ in range(n):
            if self.n_issued == len(self.generation):
                if self.generation and None in self.generation_rewards:
                    raise ValueError("CMA-ES: tell the rewards of the current generation before asking for more")
                self.generation = self.es.ask()
                self.generation_rewards = [None] * len(self.generation)
                self.n_issued = 0
            w = torch.from_numpy(self.generation[self.n_issued]).to(DTYPE)
            self.n_issued += 1
            proposals.append((w, w, "search"))
        return proposals

    def ask_limit(self) -> int:
        if self.n_issued < len(self.generation):
            return len(self.generation) - self.n_issued
        return 0 if None in self.generation_rewards else self.es.popsize

    def _observe(self, proposals: list[Proposal], rewards: torch.Tensor) -> None:
        for proposal, reward in zip(proposals, rewards.tolist()):
            index = next((i for i, x in enumerate(self.generation)
                          if np.array_equal(x, proposal.weights.numpy())), None)
            if index is None:
                raise ValueError(f"proposal {proposal.id} is not from CMA-ES's current generation")
            self.generation_rewards[index] = reward
        if self.n_issued == len(self.generation) and None not in self.generation_rewards:
            self.es.tell(self.generation, list(-np.asarray(self.generation_rewards)))
            self.told_generations.append(torch.tensor(self.generation_rewards, dtype=DTYPE))
            self.generation, self.generation_rewards, self.n_issued = [], [], 0

    def _state(self) -> dict:
        current = [float("nan") if r is None else r for r in self.generation_rewards]
        return {"told_generations": list(self.told_generations), "n_issued": self.n_issued,
                "current_rewards": torch.tensor(current, dtype=DTYPE)}

    def _load_state(self, state: dict) -> None:
        self._start()
        for rewards in state["told_generations"]:
            self.generation = self.es.ask()
            self.es.tell(self.generation, list(-rewards.numpy()))
            self.told_generations.append(rewards)
        self.generation, self.generation_rewards, self.n_issued = [], [], 0
        if state["n_issued"]:
            self.generation = self.es.ask()
            self.n_issued = int(state["n_issued"])
            self.generation_rewards = [None if np.isnan(r) else r for r in state["current_rewards"].tolist()]
