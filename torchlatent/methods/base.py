"""The method protocol: what every optimiser of ProMP weights offers.

A method is built from the demonstrations' ProMP weights W (N, D) and rewards R (N,), its options
and a seed. ``ask(n)`` returns n :class:`Proposal` s (weights to execute and the method's own
search point), ``tell(proposals, rewards)`` reports what they earned. Given the seed and the
sequence of asks and tells a method is deterministic, and ``state_dict()`` /
``load_state_dict()`` (tensors, numbers and strings only) restore it exactly mid-run.

    >>> method = make_method("mi-gplvm", W, R, seed=0, n_seed=10)
    >>> [proposal] = method.ask()
    >>> method.tell([proposal], [reward_of(proposal.weights)])

New methods subclass :class:`Method` and are registered with :func:`torchlatent.methods.register`;
the config's choices, the CLI's help and the sweep's grid all read the registry.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import ClassVar

import torch

from torchlatent._checks import as_tensor, check_positive_int
from torchlatent.methods.options import Option, as_option


@dataclass
class Proposal:
    """One motion a method wants executed.

    Attributes:
        id: the method's running count of proposals, from 0.
        weights: (D,) ProMP weights to execute.
        point: the method's search point: (Q,) latent point, or (D,) weights.
        phase: ``"seed"`` (a demonstration re-executed to seed a surrogate) or ``"search"``.
    """

    id: int
    weights: torch.Tensor
    point: torch.Tensor
    phase: str

    def state_dict(self) -> dict:
        return {"id": self.id, "weights": self.weights, "point": self.point, "phase": self.phase}

    @classmethod
    def from_state_dict(cls, state: dict) -> "Proposal":
        return cls(int(state["id"]), state["weights"], state["point"], state["phase"])


class Method:
    """Base class of every method: proposal bookkeeping, reward checks, state.

    Subclasses set ``name`` and ``OPTIONS`` (option name -> :class:`Option`, or a plain default),
    and implement ``_propose(n, pending)``, ``_observe(proposals, rewards)``,
    ``_state()`` and ``_load_state(state)``.

    Args:
        weights: (N, D) ProMP weights of the demonstrations.
        rewards: (N,) their rewards.
        seed: seed of every random choice of the method.
        n_seed: seed proposals (re-executed demonstrations) before the search, for the methods
            that seed a surrogate; others ignore it.
        options: the method's own options (``OPTIONS``).
    """

    name: ClassVar[str] = ""
    OPTIONS: ClassVar[dict[str, Option]] = {}

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        self.demo_weights = as_tensor(weights, "weights", ndim=2)
        self.demo_rewards = as_tensor(rewards, "rewards", ndim=1)
        if self.demo_rewards.shape[0] != self.demo_weights.shape[0]:
            raise ValueError(f"rewards has {self.demo_rewards.shape[0]} entries for "
                             f"{self.demo_weights.shape[0]} demos")
        self.seed = check_positive_int(seed, "seed", minimum=0)
        self.n_seed = check_positive_int(n_seed, "n_seed", minimum=0)
        self.options = self.check_options(options)
        self.pending: dict[int, Proposal] = {}
        self.n_proposed = 0
        self.n_told = 0

    @classmethod
    def declared_options(cls) -> dict[str, Option]:
        """``OPTIONS`` as :class:`Option` s (a plain default declares an option of its type)."""
        return {key: as_option(declared) for key, declared in cls.OPTIONS.items()}

    @classmethod
    def defaults(cls) -> dict:
        """Every option's default."""
        return {key: option.default for key, option in cls.declared_options().items()}

    @classmethod
    def stored_options(cls, options: dict) -> dict:
        """A run's stored options (from an older version, which may lack options added since)
        completed with each missing option's :attr:`Option.before`, so the run goes on as it began."""
        added = {key: option.before(options) if callable(option.before) else option.before
                 for key, option in cls.declared_options().items() if key not in options and option.before is not None}
        return {**added, **options}

    @classmethod
    def check_options(cls, options: dict) -> dict:
        """The defaults updated by ``options``, each checked by its :class:`Option`; unknown keys raise."""
        declared = cls.declared_options()
        unknown = sorted(set(options) - set(declared))
        if unknown:
            close = difflib.get_close_matches(unknown[0], list(declared), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"method {cls.name!r} has no option {unknown[0]!r}{hint}; options: {sorted(declared)}")
        merged = {key: option.check(cls.name, key, options.get(key, option.default))
                  for key, option in declared.items()}
        cls.check_ranges(merged)
        return merged

    @classmethod
    def check_ranges(cls, options: dict) -> None:
        """Raise ValueError naming options whose values do not go together (subclasses extend)."""

    # ------------------------------------------------------------------ protocol
    def ask(self, n: int = 1) -> list[Proposal]:
        """``n`` new proposals; proposals asked earlier and not yet told stay pending."""
        n = check_positive_int(n, "n")
        made = []
        for weights, point, phase in self._propose(n, list(self.pending.values())):
            proposal = Proposal(self.n_proposed, weights.detach().clone(), point.detach().clone(), phase)
            self.n_proposed += 1
            self.pending[proposal.id] = proposal
            made.append(proposal)
        return made

    @property
    def latent_model(self):
        """The fitted latent model whose points ``Proposal.point`` are (an :class:`MIGPLVM`), for
        the run's model.pt and latent plot; None for a method that searches elsewhere."""
        return None

    def ask_limit(self) -> int | None:
        """How many new proposals ``ask`` can make before the next tell (None: any number);
        population methods cannot start a generation while the last one has untold members, and
        a surrogate method with fewer than two rewards can only hand out its seed proposals."""
        return None

    def tell(self, proposals: list[Proposal], rewards) -> None:
        """Rewards (n,) of pending ``proposals``; unknown or already told proposals raise."""
        proposals = list(proposals)
        rewards = as_tensor(rewards, "rewards", ndim=1)
        if rewards.shape[0] != len(proposals):
            raise ValueError(f"rewards has {rewards.shape[0]} entries for {len(proposals)} proposals")
        ids = [p.id for p in proposals]
        for i in ids:
            if i not in self.pending:
                state = "was already told" if i < self.n_proposed else "was never asked"
                raise ValueError(f"proposal {i} {state}")
        if len(set(ids)) != len(ids):
            raise ValueError(f"proposals lists a proposal twice: {ids}")
        told = [self.pending.pop(i) for i in ids]
        self.n_told += len(told)
        self._observe(told, rewards)

    def state_dict(self) -> dict:
        """Tensors, numbers and strings that restore this method exactly (:meth:`load_state_dict`)."""
        return {"name": self.name, "n_proposed": self.n_proposed, "n_told": self.n_told,
                "pending": [p.state_dict() for p in self.pending.values()], "method": self._state()}

    def load_state_dict(self, state: dict) -> None:
        """Restore a state from :meth:`state_dict` of a method built with the same arguments."""
        if state["name"] != self.name:
            raise ValueError(f"state is of method {state['name']!r}, not {self.name!r}")
        self.n_proposed, self.n_told = int(state["n_proposed"]), int(state["n_told"])
        self.pending = {int(p["id"]): Proposal.from_state_dict(p) for p in state["pending"]}
        self._load_state(state["method"])

    # ------------------------------------------------------------------ for subclasses
    def _propose(self, n: int, pending: list[Proposal]) -> list[tuple[torch.Tensor, torch.Tensor, str]]:
        raise NotImplementedError

    def _observe(self, proposals: list[Proposal], rewards: torch.Tensor) -> None:
        raise NotImplementedError

    def _state(self) -> dict:
        raise NotImplementedError

    def _load_state(self, state: dict) -> None:
        raise NotImplementedError

    def seed_indices(self) -> torch.Tensor:
        """``n_seed`` distinct demo indices drawn with ``seed``: the seed proposals."""
        n_demos = self.demo_weights.shape[0]
        if self.n_seed < 2:
            raise ValueError(f"n_seed must be >= 2 for method {self.name!r}, got {self.n_seed}")
        if self.n_seed > n_demos:
            raise ValueError(f"n_seed={self.n_seed} exceeds the number of demos {n_demos}")
        return torch.randperm(n_demos, generator=torch.Generator().manual_seed(self.seed))[: self.n_seed]


class SeededSurrogateMethod(Method):
    """A method that re-executes ``n_seed`` demos, then asks a :class:`BayesianOptimizer`.

    Subclasses provide ``surrogate`` (a :class:`torchlatent.bo.optimizer.BayesianOptimizer` over their
    search space), ``_seed_point(index) -> (weights, point)`` for demo ``index`` and
    ``_decode(points (M, P)) -> weights (M, D)``. Pending points enter the acquisition as
    ``X_pending``, so a batch or a re-ask never repeats a point that is being executed.
    """

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        self.seed_queue = self.seed_indices()

    def _propose(self, n: int, pending: list[Proposal]):
        proposals = []
        while len(proposals) < n and self.seed_queue.numel():
            weights, point = self._seed_point(int(self.seed_queue[0]))
            self.seed_queue = self.seed_queue[1:]
            proposals.append((weights, point, "seed"))
        if len(proposals) < n:
            waiting = [p.point for p in pending] + [point for _, point, _ in proposals]
            points = self.surrogate.suggest(n - len(proposals), torch.stack(waiting) if waiting else None)
            proposals += [(w, x, "search") for w, x in zip(self._decode(points), points)]
        return proposals

    def ask_limit(self) -> int | None:
        """Any number once the surrogate has two observations; before that only the queued
        proposals that need no surrogate (the seed trials): the search comes after their tells."""
        return None if self.surrogate.train_X.shape[0] >= 2 else self._queued()

    def _queued(self) -> int:
        """Proposals still to hand out that need no surrogate."""
        return int(self.seed_queue.numel())

    def _observe(self, proposals: list[Proposal], rewards: torch.Tensor) -> None:
        self.surrogate.observe(torch.stack([p.point for p in proposals]), rewards)
