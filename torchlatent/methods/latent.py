"""The paper's method (Algorithm 1) as registered methods: UCB in a GPLVM latent space.

``mi-gplvm``: MI-weighted GPLVM (Eq. 15) of the demonstrations' weights; ``gplvm``: the plain
GPLVM. Both first propose the reprojections of ``n_seed`` randomly chosen demos (their latent
points decoded; the demos' own rewards do not enter the surrogate, as in the paper), then the
argmax of UCB (Eqs. 12-13) of a GP surrogate over Omega_X, decoded to weights (Eqs. 5-6).
"""

from __future__ import annotations

import torch

from torchlatent._checks import DTYPE
from torchlatent.bo import ContextualOptimizer, optimizer_from_state_dict
from torchlatent.bo.optimizer import BATCHES, BayesianOptimizer
from torchlatent.methods.base import Proposal, SeededSurrogateMethod
from torchlatent.methods.options import Option
from torchlatent.methods.warm_start import RELEVANCE, WarmStart, check_greedy_batches
from torchlatent.models.gplvm import MIGPLVM
from torchlatent.relevance.mi import CORRECTIONS, ESTIMATORS


class MIGPLVMUCB(SeededSurrogateMethod):
    """Algorithm 1 with the MI-weighted GPLVM.

    Options: ``latent_dim`` (Q, paper 4), ``kappa`` (UCB weight, paper 1), ``weighting``
    (``sqrt``: Eq. 15, default; ``linear``: Eq. 17 as printed), ``mi_floor``, ``mi_estimator``,
    ``mi_correction`` (:class:`torchlatent.relevance.weighting.MIWeighting`), ``surrogate_refit_every``
    (1: the surrogate's hyperparameters fitted afresh every step, the paper's; k > 1: afresh
    every k observations and warm-started in between, :class:`torchlatent.bo.optimizer.BayesianOptimizer`),
    ``batch_acquisition`` (``greedy``: sequential qUCB, default; ``pure-exploration``: GP-UCB-PE)
    for batches of ``batch_size`` > 1.

    Example:
        >>> method = MIGPLVMUCB(W, R, seed=0, n_seed=10, latent_dim=4)
        >>> [p] = method.ask()              # p.point (4,) latent, p.weights (D,)
        >>> method.tell([p], [reward])
    """

    name = "mi-gplvm"
    OPTIONS = {
        "latent_dim": Option(4, "Q, the latent dimension (paper: 4)", low=1),
        "kappa": Option(1.0, "UCB exploration weight: mu + kappa sigma (paper: 1)", low=0.0),
        "weighting": Option("sqrt", "Y_MI = W M^(1/2) (Eq. 15) or W M (Eq. 17 as printed)", choices=("sqrt", "linear")),
        "mi_floor": Option(0.05, "floor of the normalised MI weights", low=0.0, high=1.0),
        "mi_estimator": Option("binned", "MI estimator", choices=ESTIMATORS),
        "mi_correction": Option("permutation", "bias correction of the MI estimate",
                                choices=tuple(c or "none" for c in CORRECTIONS)),
        "surrogate_refit_every": Option(1, "surrogate hyperparameters fitted afresh every k observations", low=1),
        "batch_acquisition": Option("greedy", "batches: sequential qUCB or GP-UCB-PE", choices=BATCHES),
    }

    supports_warm_start = True

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        self._gplvm: MIGPLVM | None = None
        self._surrogate: BayesianOptimizer | None = None
        self.first_queue = torch.empty(0, self.demo_weights.shape[1], dtype=DTYPE)

    def warm_start(self, earlier: WarmStart) -> None:
        """Start from earlier runs at other contexts and/or with given first proposals.

        Earlier weights are projected into this latent space (:meth:`MIGPLVM.project`) and, with
        their rewards and contexts, make the surrogate a :class:`ContextualOptimizer` at
        ``earlier.context``; they replace the seed trials when the fitted context kernel relates
        the new context to theirs (``relevance() >= RELEVANCE``), else the seed trials stay.
        ``earlier.first`` (K, D) are proposed first (phase ``"hint"``, point: their projection).
        Zero earlier rollouts and K = 0 change nothing.
        """
        if self.n_proposed:
            raise ValueError("warm_start must come before the first ask")
        if earlier.n_rollouts:
            check_greedy_batches(self.options)
            surrogate = ContextualOptimizer(self.gplvm.bounds, earlier.context, earlier.context_scale,
                                            kappa=self.options["kappa"], seed=self.seed)
            surrogate.observe(self.gplvm.project(earlier.weights), earlier.rewards, earlier.contexts)
            if earlier.n_rollouts >= 2 and surrogate.relevance() >= RELEVANCE:
                self.seed_queue = self.seed_queue[:0]
            self._surrogate = surrogate
        self.first_queue = earlier.first.clone()

    def _propose(self, n: int, pending):
        first = []
        while len(first) < n and self.first_queue.shape[0]:
            weights, self.first_queue = self.first_queue[0], self.first_queue[1:]
            first.append((weights, self.gplvm.project(weights[None])[0], "hint"))
        if len(first) == n:
            return first
        pending = list(pending) + [Proposal(-1, weights, point, phase) for weights, point, phase in first]
        return first + super()._propose(n - len(first), pending)

    def _queued(self) -> int:
        return super()._queued() + int(self.first_queue.shape[0])

    @property
    def latent_model(self) -> MIGPLVM:
        return self.gplvm

    @property
    def gplvm(self) -> MIGPLVM:
        """The fitted (MI-)GPLVM of the demonstrations (fitted on first use)."""
        if self._gplvm is None:
            o = self.options
            correction = None if o["mi_correction"] == "none" else o["mi_correction"]
            self._gplvm = MIGPLVM(latent_dim=o["latent_dim"], weighting=o.get("weighting", "none"),
                                  mi_floor=o["mi_floor"],
                                  mi_options={"estimator": o["mi_estimator"], "correction": correction})
            self._gplvm.fit(self.demo_weights, self.demo_rewards)
        return self._gplvm

    @property
    def surrogate(self) -> BayesianOptimizer:
        """The reward surrogate over Omega_X with its observations."""
        if self._surrogate is None:
            self._surrogate = BayesianOptimizer(self.gplvm.bounds, kappa=self.options["kappa"], seed=self.seed,
                                                refit_every=self.options["surrogate_refit_every"],
                                                batch=self.options["batch_acquisition"])
        return self._surrogate

    def _seed_point(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        point = self.gplvm.latent[index]
        return self.gplvm.decode(point), point

    def _decode(self, points: torch.Tensor) -> torch.Tensor:
        return self.gplvm.decode(points)

    def _state(self) -> dict:
        state = {"gplvm": self.gplvm.state_dict(), "surrogate": self.surrogate.state_dict(),
                 "seed_queue": self.seed_queue}
        return {**state, "first_queue": self.first_queue} if self.first_queue.shape[0] else state

    def _load_state(self, state: dict) -> None:
        self._gplvm = MIGPLVM.from_state_dict(state["gplvm"])
        self._surrogate = optimizer_from_state_dict(state["surrogate"])
        self.seed_queue = state["seed_queue"]
        self.first_queue = state.get("first_queue", self.first_queue[:0])


class GPLVMUCB(MIGPLVMUCB):
    """Algorithm 1 with the plain GPLVM (no MI weighting): the paper's comparison."""

    name = "gplvm"
    OPTIONS = {k: v for k, v in MIGPLVMUCB.OPTIONS.items() if k != "weighting"}
