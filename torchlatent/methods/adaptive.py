"""``mi-gplvm-adaptive``: the paper's latent UCB with the extensions its Sec. V names.

It starts like ``mi-gplvm`` (the same MI-GPLVM of the demos, the same seed proposals), and each
extension is an option, so that each one's contribution can be measured:

1. ``refit_every`` = k > 0: every k tells, the MI weighting and the GPLVM are refitted on the
   demonstrations plus every executed rollout, weighted toward high reward by the rank weights
   of Tripp et al. ("Sample-Efficient Optimization in the Latent Space of Deep Generative Models
   via Weighted Retraining", NeurIPS 2020, Sec. 3):

       w_i proportional to 1 / (k_rank * M + rank_i),   rank_i = 0 for the best of the M rows,

   scaled to max 1. A GPLVM likelihood does not factorise over rows, so a weight raises row i's
   likelihood term to the power w_i, i.e. its noise variance is sigma^2 / w_i
   (:meth:`torchlatent.models.gplvm.GPLVM.refit`), as the MI weighting does per dimension (Eq. 15).
   The fit is warm-started (previous latent points, new rows at their projection, previous
   hyperparameters, ``refit_iter`` L-BFGS steps). Every observation keeps its reward and gets its
   point in the new space: its fitted latent point (and residual coordinates, step 2).
2. ``explore``: ``none`` searches the decoded manifold only (as the paper). ``residual`` adds P =
   ``residual_dim`` coordinates r along the leading principal directions V (D, P) of the demos'
   MI-weighted weights, in units of their standard deviations s (P,):

       w(z, r) = untransform(mu(z) + V (s * r)),   mu: the GPLVM mean (Eq. 6),

   so a proposal can leave the manifold; ``full`` takes every principal direction (the whole
   weight space, shaped by the demos' covariance). With exploration the latent box is widened by
   ``box_margin`` of its width on each side, and r lies in [-residual_range, residual_range]^P.
3. ``trust_region``: UCB is maximised in a TuRBO trust region around the incumbent
   (:class:`torchlatent.bo.trust_region.TrustRegion`; Eriksson et al. 2019) instead of the whole
   box; a region that shrinks below L_min restarts at L_init around the incumbent, data kept.
4. ``gplvm``: ``map`` (MAP latent points, the paper's) or ``bayesian`` (variational latent
   points, :class:`torchlatent.models.bayesian_gplvm.BayesianMIGPLVM`).
5. ``reward_transform``: ``log`` (default) fits the surrogate to -log(-R) instead of R, so that
   on Eq. 18's R = -d^2 it resolves millimetres next to decimetres (standardised R puts 1 mm and
   3 mm within the surrogate's noise); ``none`` fits R.
6. Warm start (:meth:`AdaptiveMIGPLVM.warm_start`): earlier runs at other contexts make the
   surrogate a :class:`torchlatent.bo.contextual.ContextualOptimizer` over (search point, context);
   their weights are projected into the current search space (:meth:`points_of`), again after
   every refit, and their rewards enter through the same ``reward_transform``.

Defaults (chosen on a tuning bowl, README): refit every 10 tells, rank_k 0.1, no exploration
off the manifold (both designs are options), trust region on, MAP GPLVM, log rewards. With
``refit_every=0, explore="none", trust_region=False, reward_transform="none"`` it is ``mi-gplvm``.
"""

from __future__ import annotations

import torch

from torchlatent._checks import DTYPE
from torchlatent.bo import ContextualOptimizer, optimizer_from_state_dict
from torchlatent.bo.optimizer import BayesianOptimizer
from torchlatent.bo.trust_region import TrustRegion, lengthscales_of
from torchlatent.methods.base import Method, Proposal
from torchlatent.methods.latent import MIGPLVMUCB
from torchlatent.methods.options import Option
from torchlatent.methods.warm_start import RELEVANCE, WarmStart, check_greedy_batches
from torchlatent.models.bayesian_gplvm import BayesianMIGPLVM
from torchlatent.models.gplvm import MIGPLVM

EXPLORE = ("none", "residual", "full")
EMBEDDINGS = {"map": MIGPLVM, "bayesian": BayesianMIGPLVM}


def rank_weights(rewards: torch.Tensor, k: float) -> torch.Tensor:
    """Tripp et al.'s rank weights 1 / (k M + rank) of rewards (M,), scaled to max 1 (ties: the
    earlier row ranks first)."""
    order = torch.argsort(-rewards, stable=True)
    rank = torch.empty_like(order)
    rank[order] = torch.arange(rewards.shape[0])
    weights = 1.0 / (k * rewards.shape[0] + rank.to(DTYPE))
    return weights / weights.max()


class AdaptiveMIGPLVM(Method):
    """MI-GPLVM + UCB with refits, off-manifold exploration, a trust region, optional Bayesian GPLVM.

    Options (besides those of ``mi-gplvm``): ``refit_every`` (k tells between refits; 0: never),
    ``refit_iter``, ``rank_k``, ``explore`` (``none`` | ``residual`` | ``full``),
    ``residual_dim``, ``residual_range``, ``box_margin``, ``trust_region``,
    ``failure_tolerance`` (tau_fail; 0: the paper's max(4, d)), ``gplvm`` (``map`` | ``bayesian``),
    ``reward_transform`` (``none`` | ``log``: the surrogate models -log(-R)).
    A search point is (Q + P,): latent z, then the residual r (P = 0 without exploration).

    Example:
        >>> method = AdaptiveMIGPLVM(W, R, seed=0, n_seed=10)
        >>> [p] = method.ask()                 # p.point (Q + P,), p.weights (D,)
        >>> method.tell([p], [reward])
    """

    name = "mi-gplvm-adaptive"
    OPTIONS = {
        **MIGPLVMUCB.OPTIONS,
        "refit_every": Option(10, "tells between refits of the GPLVM on the rank-weighted data (0: never)", low=0),
        "refit_iter": Option(50, "optimiser iterations of a refit", low=1),
        "rank_k": Option(0.1, "k of the rank weights 1 / (k M + rank)", low=0.0, low_open=True),
        "explore": Option("none", "search beyond the latent space: none, residual directions, or all weights",
                          choices=EXPLORE),
        "residual_dim": Option(4, "P, residual directions searched with explore=residual", low=1),
        "residual_range": Option(2.0, "half-width of the residual box, in residual standard deviations",
                                 low=0.0, low_open=True),
        "box_margin": Option(0.25, "margin added to the latent box, as a fraction of its width", low=0.0),
        "trust_region": Option(True, "search inside a TuRBO trust region around the incumbent"),
        "failure_tolerance": Option(0, "tau_fail of the trust region (0: max(4, d))", low=0),
        "gplvm": Option("map", "the latent model: MAP GPLVM or Bayesian GPLVM", choices=tuple(EMBEDDINGS)),
        "reward_transform": Option("log", "the surrogate models R or -log(-R)", choices=("none", "log")),
    }

    supports_warm_start = True

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        o = self.options
        D = self.demo_weights.shape[1]
        if o["latent_dim"] > D:
            raise ValueError(f"option 'latent_dim' = {o['latent_dim']} exceeds the data dimension D={D}")
        self.n_residual = {"none": 0, "residual": min(o["residual_dim"], D), "full": D}[o["explore"]]
        self.seed_queue = self.seed_indices()
        correction = None if o["mi_correction"] == "none" else o["mi_correction"]
        self.embedding = EMBEDDINGS[o["gplvm"]](
            latent_dim=o["latent_dim"], weighting=o["weighting"], mi_floor=o["mi_floor"],
            mi_options={"estimator": o["mi_estimator"], "correction": correction})
        self.embedding.fit(self.demo_weights, self.demo_rewards)
        self.obs_W = torch.empty(0, D, dtype=DTYPE)  # executed weights, in the order told
        self.obs_R = torch.empty(0, dtype=DTYPE)
        self.n_fitted = 0  # observations in the embedding's training set (the first ones)
        self.n_since_refit = 0
        self.pending_points: dict[int, torch.Tensor] = {}  # id -> point in the current coordinates
        self.n_search = self.n_on_face = 0  # search proposals, and those on a face of the box
        self.region = TrustRegion(self.dim, failure_tolerance=o["failure_tolerance"]) if o["trust_region"] else None
        self.earlier: WarmStart | None = None  # earlier runs at other contexts (warm start)
        self.first_queue = torch.empty(0, D, dtype=DTYPE)  # weights to propose before anything else
        self._new_directions()
        self._new_surrogate()

    def warm_start(self, earlier: WarmStart) -> None:
        """Start from earlier runs at other contexts and/or with given first proposals.

        The earlier weights (M, D) get their search points (:meth:`points_of`) and, with
        ``target(rewards)`` and their contexts, make the surrogate a :class:`ContextualOptimizer`
        at ``earlier.context``; every refit projects them again into the new space. They replace
        the seed trials when the fitted context kernel relates the new context to theirs
        (``relevance() >= RELEVANCE``). ``earlier.first`` (K, D) are proposed first (phase
        ``"hint"``). Zero earlier rollouts and K = 0 change nothing.
        """
        if self.n_proposed:
            raise ValueError("warm_start must come before the first ask")
        if earlier.n_rollouts:
            check_greedy_batches(self.options)
            self.earlier = earlier
            points = self.points_of(earlier.weights)
            self._new_surrogate(points)
            self._observe_earlier(points)
            if earlier.n_rollouts >= 2 and self.surrogate.relevance() >= RELEVANCE:
                self.seed_queue = self.seed_queue[:0]
        self.first_queue = earlier.first.clone()

    @property
    def latent_model(self):
        """The current (refitted) embedding when a search point is a latent point alone (no residual)."""
        return self.embedding if self.n_residual == 0 else None

    @property
    def dim(self) -> int:
        """Q + P, the dimension of a search point."""
        return self.options["latent_dim"] + self.n_residual

    # ------------------------------------------------------------------ the search space
    def _new_directions(self) -> None:
        """The residual directions V (D, P) and their demo standard deviations s (P,)."""
        Y = self.embedding.transform.transform(self.demo_weights)
        _, S, Vh = torch.linalg.svd(Y - Y.mean(0), full_matrices=False)
        P = self.n_residual
        self.directions = Vh[:P].T.contiguous()  # orthonormal in the weighted space
        self.scales = (S[:P] / (Y.shape[0] - 1) ** 0.5).clamp_min(1e-9)

    def _new_surrogate(self, carried: torch.Tensor | None = None) -> None:
        """The search box of the current embedding and an empty surrogate over it.

        The surrogate's input scaling spans the box and the ``carried`` points (M, Q + P)
        (observations may lie outside the box after a refit); proposals stay in the box.
        """
        P = self.n_residual
        demo_latent = self.embedding.latent[: self.demo_weights.shape[0]]
        low, high = demo_latent.min(0).values, demo_latent.max(0).values
        margin = self.options["box_margin"] * (high - low) if P else torch.zeros_like(low)
        reach = torch.full((P,), self.options["residual_range"], dtype=DTYPE)
        box = torch.stack([torch.cat([low - margin, -reach]), torch.cat([high + margin, reach])])
        hull = box
        if carried is not None and carried.shape[0]:
            hull = torch.stack([torch.minimum(box[0], carried.min(0).values),
                                torch.maximum(box[1], carried.max(0).values)])
        if self.earlier is None:
            self.surrogate = BayesianOptimizer(hull, kappa=self.options["kappa"], seed=self.seed,
                                               refit_every=self.options["surrogate_refit_every"],
                                               batch=self.options["batch_acquisition"])
        else:
            self.surrogate = ContextualOptimizer(hull, self.earlier.context, self.earlier.context_scale,
                                                 kappa=self.options["kappa"], seed=self.seed)
        self.box = self.surrogate.bounds.clone() if torch.equal(hull, box) else box

    def decode(self, points: torch.Tensor) -> torch.Tensor:
        """Weights (M, D) of search points (M, Q + P): w = untransform(mu(z) + V (s * r))."""
        Q = self.options["latent_dim"]
        if not self.n_residual:
            return self.embedding.decode(points)
        Y = self.embedding.gp.predict(points[:, :Q]) + (points[:, Q:] * self.scales) @ self.directions.T
        return self.embedding.transform.untransform(Y)

    def points_of(self, W: torch.Tensor, latent: torch.Tensor | None = None) -> torch.Tensor:
        """Search points (M, Q + P) of weights W (M, D): latent points (``latent``, or the
        projection), and the residual's coordinates along the directions."""
        Z = self.embedding.project(W) if latent is None else latent
        if not self.n_residual:
            return Z
        residual = self.embedding.transform.transform(W) - self.embedding.gp.predict(Z)
        return torch.cat([Z, (residual @ self.directions) / self.scales], 1)

    def target(self, rewards: torch.Tensor) -> torch.Tensor:
        """What the surrogate models: the rewards, or -log(-R) (:meth:`reward_transform` ``"log"``)."""
        if self.reward_transform() == "none":
            return rewards
        if (rewards >= 0).any():
            raise ValueError(f"option 'reward_transform' = {self.options['reward_transform']!r} takes the log of "
                             f"negative rewards (such as Eq. 18's -distance^2), got {rewards.max().item()!r}; "
                             "use reward_transform='none'")
        return -torch.log(-rewards)

    def reward_transform(self) -> str:
        """The transform of the rewards the surrogate models: ``"none"`` or ``"log"``."""
        return self.options["reward_transform"]

    def _observe_earlier(self, points: torch.Tensor) -> None:
        """The earlier runs' rollouts at their search points (M, Q + P) into the surrogate."""
        self.surrogate.observe(points, self.target(self.earlier.rewards), self.earlier.contexts)

    # ------------------------------------------------------------------ protocol
    def ask_limit(self) -> int | None:
        """Any number once the surrogate has two observations; before that the hint and seed
        proposals still queued (the search needs their rewards)."""
        if self.surrogate.train_X.shape[0] >= 2:
            return None
        return int(self.first_queue.shape[0] + self.seed_queue.numel())

    def _propose(self, n: int, pending: list[Proposal]):
        proposals = []
        while len(proposals) < n and self.first_queue.shape[0]:
            weights, self.first_queue = self.first_queue[0], self.first_queue[1:]
            proposals.append((weights, self.points_of(weights[None])[0], "hint"))
        while len(proposals) < n and self.seed_queue.numel():
            z = self.embedding.latent[int(self.seed_queue[0])]
            self.seed_queue = self.seed_queue[1:]
            point = torch.cat([z, torch.zeros(self.n_residual, dtype=DTYPE)])
            proposals.append((self.embedding.decode(z), point, "seed"))
        if len(proposals) < n:
            waiting = [self.pending_points[p.id] for p in pending] + [x for _, x, _ in proposals]
            points = self.surrogate.suggest(n - len(proposals), torch.stack(waiting) if waiting else None,
                                            bounds=self._search_box())
            self._count_faces(points)
            proposals += [(w, x, "search") for w, x in zip(self.decode(points), points)]
        for i, (_, point, _) in enumerate(proposals):
            self.pending_points[self.n_proposed + i] = point
        return proposals

    def _search_box(self) -> torch.Tensor:
        """Where the next proposals may lie: the box, or the trust region inside it."""
        if self.region is None:
            return self.box
        low, width = self.box[0], self.box[1] - self.box[0]
        unit = ((self._incumbent() - low) / width).clamp(0, 1)
        scaling = (self.surrogate.bounds[1] - self.surrogate.bounds[0]) / width  # surrogate units -> box units
        model = self.surrogate.model or self.surrogate.fit()
        return low + width * self.region.box(unit, lengthscales_of(model) * scaling)

    def _incumbent(self) -> torch.Tensor:
        """The trust region's centre (Q + P,): the best of the run's own observations; before
        the first (warm-started), the earlier point of highest posterior mean at the current
        context (earlier rewards were earned at other contexts)."""
        X, R = self.surrogate.train_X, self.surrogate.train_R
        own = X.shape[0] - (0 if self.earlier is None else self.earlier.n_rollouts)
        if own:
            return X[-own:][R[-own:].argmax()]
        return X[self.surrogate.predict(X)[0].argmax()]

    def _count_faces(self, points: torch.Tensor) -> None:
        Q = self.options["latent_dim"]
        low, high = self.box[:, :Q]
        tol = 1e-6 * (high - low)
        on_face = ((points[:, :Q] - low).abs() <= tol) | ((high - points[:, :Q]).abs() <= tol)
        self.n_search += points.shape[0]
        self.n_on_face += int(on_face.any(1).sum())

    def _observe(self, proposals: list[Proposal], rewards: torch.Tensor) -> None:
        best_before = float(self.obs_R.max()) if self.obs_R.numel() else None
        points = torch.stack([self.pending_points.pop(p.id) for p in proposals])
        self.obs_W = torch.cat([self.obs_W, torch.stack([p.weights for p in proposals])])
        self.obs_R = torch.cat([self.obs_R, rewards])
        self.surrogate.observe(points, self.target(rewards))
        searched = torch.tensor([p.phase == "search" for p in proposals])
        if self.region is not None and best_before is not None and searched.any():
            self.region.update(best_before, rewards[searched])
            if self.region.expired:
                self.region.restart()
        self.n_since_refit += len(proposals)
        k = self.options["refit_every"]
        if k and self.n_since_refit >= k:
            self.refit()

    def refit(self) -> None:
        """Refit the MI weighting and the GPLVM on demos + observations (rank-weighted, warm
        start) and carry every observation and pending proposal into the new space."""
        n_demos = self.demo_weights.shape[0]
        W = torch.cat([self.demo_weights, self.obs_W])
        R = torch.cat([self.demo_rewards, self.obs_R])
        previous = self.embedding.latent
        new = self.obs_W[self.n_fitted:]
        X_init = torch.cat([previous, self.embedding.project(new, max_iter=20)]) if new.shape[0] else previous
        self.embedding.refit(W, R, X_init, rank_weights(R, self.options["rank_k"]), self.options["refit_iter"])
        self.n_fitted, self.n_since_refit = self.obs_W.shape[0], 0
        self._new_directions()
        points = self.points_of(self.obs_W, self.embedding.latent[n_demos:])
        for i in sorted(self.pending_points):
            self.pending_points[i] = self.points_of(self.pending[i].weights[None])[0]
        earlier = points[:0] if self.earlier is None else self.points_of(self.earlier.weights)
        self._new_surrogate(torch.cat([earlier, points, *[x[None] for x in self.pending_points.values()]]))
        if self.earlier is not None:
            self._observe_earlier(earlier)
        self.surrogate.observe(points, self.target(self.obs_R))

    # ------------------------------------------------------------------ state
    def _state(self) -> dict:
        state = {"embedding": self.embedding.state_dict(), "seed_queue": self.seed_queue, "obs_W": self.obs_W,
                 "obs_R": self.obs_R, "n_fitted": self.n_fitted, "n_since_refit": self.n_since_refit,
                 "surrogate": self.surrogate.state_dict(), "box": self.box,
                 "pending_points": [[i, x] for i, x in sorted(self.pending_points.items())],
                 "n_search": self.n_search, "n_on_face": self.n_on_face,
                 "region": self.region.state_dict() if self.region is not None else "none"}
        if self.earlier is not None:
            e = self.earlier
            state["earlier"] = {"weights": e.weights, "rewards": e.rewards, "contexts": e.contexts,
                                "context": e.context, "context_scale": e.context_scale}
        return {**state, "first_queue": self.first_queue} if self.first_queue.shape[0] else state

    def _load_state(self, state: dict) -> None:
        self.embedding = EMBEDDINGS[self.options["gplvm"]].from_state_dict(state["embedding"])
        self.seed_queue, self.obs_W, self.obs_R = state["seed_queue"], state["obs_W"], state["obs_R"]
        self.n_fitted, self.n_since_refit = int(state["n_fitted"]), int(state["n_since_refit"])
        self._new_directions()
        self.surrogate = optimizer_from_state_dict(state["surrogate"])
        self.box = state["box"]
        self.pending_points = {int(i): x for i, x in state["pending_points"]}
        self.n_search, self.n_on_face = int(state["n_search"]), int(state["n_on_face"])
        self.region = None if state["region"] == "none" else TrustRegion.from_state_dict(state["region"])
        e = state.get("earlier")
        self.earlier = None if e is None else WarmStart(**e, first=self.first_queue[:0])
        self.first_queue = state.get("first_queue", self.first_queue[:0])
