"""``mi-gplvm-hybrid``: the demos' latent space as a prior over good motions, not a boundary.

Two searches share every observation of the run:

- the **latent arm** is ``mi-gplvm-adaptive`` (the MI-GPLVM of the demos, rank-weighted refits,
  UCB in a TuRBO trust region of the latent box, log rewards; :mod:`torchlatent.methods.adaptive`);
  it makes the seed trials (``seed_trials``: the reprojections of the ``n_seed`` demos of highest
  reward, ``best``, or of ``n_seed`` demos drawn at random, ``random``), and a rollout of the
  other arm enters its surrogate at its projection, while the rank-weighted refits pull the
  manifold toward the good ones;
- the **full arm** searches the full weight space around the incumbent. Search points are the
  weights in demo units, u = (w - mean_w) / s_w (s_w: the demos' per-weight standard deviations,
  the diagonal of the ProMP covariance). It starts the first time it is chosen. ``full_search``:

  - ``dfo`` (default): derivative-free trust-region steps with quadratic models of the raw
    rewards in a random ``full_dims``-dimensional affine subspace through the incumbent
    (:class:`torchlatent.methods.subspace_dfo.SubspaceDFO`: ``full_dims`` start points at
    radius ``full_radius_init`` in demo units, 2 ``full_dims`` with ``full_start="both"``, then
    model steps), unbounded, so the demos' box is no cage; when its radius collapses it restarts
    in a new random subspace through the run's incumbent. ``full_basis`` makes the subspace's
    first directions (on every restart) the demos' principal ones (``demos``: min(``latent_dim``,
    ``full_dims``, the demos' rank) of them) or, warm-started, those in which the earlier
    contexts' best weights differ (``contexts``). Its start and geometry points count in the
    arm's record only when they improve the incumbent (a failed model step counts as a failure).
  - ``gp``: a GP-UCB surrogate (:class:`torchlatent.bo.BayesianOptimizer`) over u on the demos'
    box widened by ``full_margin`` of its width on each side, fitted to *every* observation (the
    latent arm's rollouts enter at their executed weights), UCB maximised in a TuRBO trust region
    (Eriksson et al., NeurIPS 2019; :class:`torchlatent.bo.trust_region.TrustRegion`) centred at
    the incumbent, of side ``full_length_init`` (unit-cube units of the domain) shaped by the GP's
    ARD lengthscales, halved after ``full_failure_tolerance`` failures, doubled after 3
    successes, restarted at the incumbent (data kept) when it shrinks below L_min. With
    ``full_expand`` > 0 the domain is not a cage either: after every told batch, each face of the
    domain that the incumbent lies on (within 1e-3 of the domain's width) moves out by
    ``full_expand`` widths of the demos' box (at least to the incumbent), and the surrogate is
    refitted on the larger box (volume expansion: Shahriari et al., "Unbounded Bayesian
    optimization via regularization", AISTATS 2016; Ha et al., "Bayesian optimization with
    unknown search space", NeurIPS 2019). With ``full_kernel="subspace"`` the surrogate's kernel
    is SE-ARD plus a term on the weights' projections onto the demos' ``latent_dim`` principal
    directions (:func:`torchlatent.bo.kernels.subspace_kernel`).
  - ``es``: a (1+1)-evolution strategy, u* + sigma N(0, I) around the incumbent u*, unbounded,
    sigma adapted by the 1/5th success rule (:class:`torchlatent.methods.step_size.OneFifthStep`,
    first step ``full_step_init``).

A search batch *succeeds* when its best reward improves the run's best R* by more than
1e-3 |R*| (the trust region's rule). Which arm proposes is the option ``design``:

``handover`` (default): the latent arm alone until ``stall`` (2) consecutive search batches fail
(a *stall*), then the full arm alone for the rest of the run.

``portfolio``: both arms stay for the whole run. ``allocation: thompson`` (default)
draws each arm's success probability from Beta(1 + successes, 1 + failures) of its own search
batches and lets the larger draw propose (Thompson sampling of a two-armed Bernoulli bandit:
Thompson, Biometrika 1933; Chapelle & Li, NeurIPS 2011), so the executions flow to the arm that
improves the incumbent: the latent arm where the manifold holds the answer, the full arm where it
does not. With ``full_prior`` = k > 0 the full arm's prior is Beta(1, 1 + k): the latent arm
proposes first and the full arm is drawn more often only as the latent arm's failures accumulate.
A warm-started run counts ``warm_full_prior`` (10) prior failures instead: the earlier contexts'
rollouts are evidence that the demos' manifold holds good motions nearby, so the latent arm
refines the carried-over incumbent and the full arm joins once the latent arm keeps failing.
``allocation: switch`` is win-stay, lose-shift (Robbins, Bull. AMS 1952): the arm keeps
proposing until ``stall`` of its batches in a row fail, then the other arm takes over.

``grow``: a growing subspace (BAxUS, Papenmeier, Nardi & Poloczek, NeurIPS 2022: start in a
low-dimensional embedding and add dimensions as the search stalls, the observations carried into
the larger space, so no dimension is paid for before it is needed). The search point is (z, r):
the latent z and P residual coordinates along directions V (D, P) of the MI-weighted weight
space in units of scales s (as the adaptive method's ``explore="residual"``),
w = untransform(mu(z) + V (s * r)). P starts at 0 and grows at each stall to
min(D, 2 P + ``grow_dims``); the directions are the demos' principal directions (scale: their
standard deviations) followed by the coordinate axes orthogonalised against them (scale: the
median per-weight standard deviation of the demos), so the whole weight space is reached after a
few growths. Each growth refits the embedding and carries every observation and pending point
into the new coordinates (:meth:`AdaptiveMIGPLVM.refit`); the trust region restarts in the new
dimension.

Warm start (``context_prior``): ``seen`` (default) sets the context kernel's length scale so that
its LogNormal(0, 1) prior (in units of the scale) has its mode exp(-1) scale at the largest
distance between the new context and the earlier ones: the contexts seen are one prior length
scale apart, so bowls 2-6 cm away are related, not independent; ``task`` keeps the task's
``context_scale`` (as ``mi-gplvm-adaptive``, whose fitted length stayed at the prior's mode).

Rewards (``reward_transform``): ``auto`` (default) fits both arms' surrogates to -log(-R) in a
run from scratch (as ``mi-gplvm-adaptive``: millimetres resolved next to decimetres) and to R
itself when warm-started from other contexts. Eq. 18's R = -||p - c||^2 changes smoothly with
the context c, so a GP over (point, context) carries the earlier bowls' rewards over to a new
one; -log(-R) = -2 log ||p - c|| peaks sharply at each earlier bowl's own best motion, a shape
that does not move with the context, so it carries over much less.

Example:
    >>> method = HybridMIGPLVM(W, R, seed=0, n_seed=3, latent_dim=2)
    >>> [p] = method.ask()          # p.point: (Q,) latent point, or (D,) demo units (full arm)
    >>> method.tell([p], [reward])
    >>> method.stage                # the arm of the last batch: "latent" or "full"
    >>> method.arm_record           # (2, 2) successes and failures of the latent and full arms
"""

from __future__ import annotations

import math

import numpy as np
import torch

from torchlatent._checks import DTYPE
from torchlatent.bo import optimizer_from_state_dict
from torchlatent.bo.contextual import ContextualOptimizer
from torchlatent.bo.optimizer import BayesianOptimizer
from torchlatent.bo.trust_region import TrustRegion, improves, lengthscales_of
from torchlatent.methods.adaptive import AdaptiveMIGPLVM
from torchlatent.methods.base import Proposal
from torchlatent.methods.options import Option
from torchlatent.methods.step_size import OneFifthStep
from torchlatent.methods.subspace_dfo import STARTS, SubspaceDFO
from torchlatent.methods.warm_start import WarmStart

DESIGNS = ("handover", "grow", "portfolio")
CONTEXT_PRIORS = ("seen", "task")
ALLOCATIONS = ("switch", "thompson")
REWARD_TRANSFORMS = ("auto", "none", "log")
FULL_KERNELS = ("ard", "subspace")
FULL_SEARCHES = ("gp", "es", "dfo")
FULL_BASES = ("random", "demos", "contexts")
SEED_TRIALS = ("random", "best")
ARMS = ("latent", "full")  # the values of ``stage``: the arm that proposes the next search batch


def seen_context_scale(contexts: torch.Tensor, context: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """(C,) context scale whose LogNormal(0, 1) length-scale prior has its mode (exp(-1) scale) at
    the largest distance d_max between ``context`` (C,) and ``contexts`` (M, C): e * d_max in every
    coordinate; ``fallback`` (C,) if every earlier context equals the new one."""
    d_max = float((contexts - context).norm(dim=-1).max()) if contexts.shape[0] else 0.0
    if d_max <= 0:
        return fallback.clone()
    return torch.full_like(fallback, math.e * d_max)


def _principal(X: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int]:
    """(Vh (r', D), S (r',), r) of the SVD of the centred rows of X (M, D), r the number of singular
    values above 1e-9 of the largest (the numerical rank; S is in decreasing order)."""
    _, S, Vh = torch.linalg.svd(X - X.mean(0), full_matrices=False)
    return Vh, S, int((S > 1e-9 * S.max().clamp_min(1e-300)).sum())


def _stream(seed: int, index: int, purpose: int) -> int:
    """A torch seed of its own for each (run seed, index, purpose)."""
    return int(np.random.SeedSequence([seed % 2**64, index, purpose]).generate_state(1)[0])


class HybridMIGPLVM(AdaptiveMIGPLVM):
    """The latent and the full-space search, executions allocated by their successes
    (``portfolio``), or the latent search until it stalls, then the full weight space
    (``handover``) or a growing residual subspace (``grow``); every observation kept.

    Options (besides those of ``mi-gplvm-adaptive``, which govern the latent arm): ``design``
    (``portfolio`` | ``handover`` | ``grow``), ``allocation`` (``thompson`` | ``switch``, portfolio),
    ``stall`` (failed search batches in a row that make a hand-over, a growth or a switch),
    ``full_margin``, ``full_expand``, ``full_length_init``, ``full_failure_tolerance``,
    ``full_refit_every``, ``full_fit_maxiter``, ``full_kernel`` (the full arm), ``full_prior``, ``warm_full_prior``
    (thompson: the full arm's prior failures from scratch and when warm-started),
    ``grow_dims`` (P grows to 2 P + grow_dims), ``context_prior`` (``seen`` | ``task``, warm start),
    ``full_search`` (``gp`` | ``es`` | ``dfo``), ``full_step_init`` (the ES's first step),
    ``full_dims``, ``full_basis``, ``full_start`` and ``full_radius_init`` (the subspace search's
    dimension, basis, start points and first radius), ``seed_trials`` (``best`` | ``random``).
    """

    name = "mi-gplvm-hybrid"
    OPTIONS = {
        **AdaptiveMIGPLVM.OPTIONS,
        "design": Option("handover", "latent and full-space arms side by side (portfolio), or at a stall hand "
                                      "over to the full weight space / grow a residual subspace", choices=DESIGNS),
        "stall": Option(2, "failed search batches in a row that make a stall (hand-over, growth, or a switch of "
                           "allocation: switch)", low=1),
        "seed_trials": Option("best", "the seed trials: the reprojections of the n_seed demos of highest "
                                      "reward (best) or of n_seed demos drawn at random (random)", choices=SEED_TRIALS,
                              before="random"),
        "full_search": Option("dfo", "the full arm: GP-UCB in a trust region (gp), a (1+1)-ES with the 1/5th "
                                    "success rule around the incumbent (es), or quadratic-model trust-region "
                                    "steps in a random subspace through it (dfo)", choices=FULL_SEARCHES,
                              before="gp"),
        "full_dims": Option(6, "full_search='dfo': the random subspace's dimension", low=1),
        "full_basis": Option("random", "full_search='dfo': the subspace's basis all random, or its first "
                                       "directions the demos' latent_dim principal ones (demos), or, when "
                                       "warm-started, those in which the earlier contexts' best weights "
                                       "differ (contexts)",
                             choices=FULL_BASES, before="random"),
        "full_start": Option("plus", "full_search='dfo': start points on both sides of the centre along each "
                                     "basis direction (both, 2 full_dims) or on one (plus, full_dims)",
                             choices=STARTS, before="both"),
        "full_radius_init": Option(1.0, "full_search='dfo': the first trust-region radius, in the demos' "
                                        "per-weight standard deviations", low=0.0, low_open=True),
        "warm_radius_init": Option(0.25, "full_search='dfo': the first trust-region radius in a run warm-started "
                                        "from earlier rollouts (full_radius_init: from scratch)", low=0.0,
                                   low_open=True, before=lambda stored: stored.get("full_radius_init", 1.0)),
        "full_step_init": Option(0.3, "full_search='es': the first step, in the demos' per-weight standard "
                                      "deviations", low=0.0, low_open=True),
        "full_margin": Option(0.0, "full-space domain beyond the demos' box, in box widths", low=0.0),
        "full_expand": Option(0.0, "full-space domain: a face the incumbent lies on moves out by this many "
                                   "demo-box widths (0: a fixed domain)", low=0.0),
        "full_length_init": Option(0.4, "first side of the full-space trust region", low=0.5**7, high=1.6),
        "full_failure_tolerance": Option(4, "failures before the full-space trust region halves", low=1),
        "full_refit_every": Option(1, "full-space surrogate hyperparameters fitted afresh every k observations "
                                      "(warm-started fits in between)", low=1),
        "full_kernel": Option("ard", "full-space surrogate kernel: SE-ARD on the weights, or that plus a term on "
                                     "their projections onto the demos' latent_dim principal directions (subspace)",
                              choices=FULL_KERNELS, before="ard"),
        "full_fit_maxiter": Option(100, "L-BFGS-B iterations of a full-space surrogate fit at most (0: to "
                                        "convergence)", low=0, before=0),
        "allocation": Option("thompson", "portfolio: Thompson sampling of each arm's Beta success rate, or "
                                         "win-stay lose-shift after `stall` failures", choices=ALLOCATIONS),
        "full_prior": Option(0, "thompson: failures the full arm's Beta prior starts with from scratch (0: "
                                "Beta(1, 1), even odds), so the latent arm proposes first", low=0),
        "warm_full_prior": Option(10, "thompson: the full arm's prior failures in a run warm-started from "
                                      "earlier rollouts (full_prior: from scratch)", low=0,
                                  before=lambda stored: stored.get("full_prior", 0)),
        "grow_dims": Option(4, "a growth takes P to 2 P + grow_dims", low=1),
        "context_prior": Option("seen", "warm start: context scale from the contexts seen, or the task's",
                                choices=CONTEXT_PRIORS),
        "reward_transform": Option("auto", "the surrogates model -log(-R) from scratch and R when warm-started "
                                           "(auto), or always R (none) or -log(-R) (log)", choices=REWARD_TRANSFORMS),
    }

    def __init__(self, weights, rewards, seed: int = 0, n_seed: int = 10, **options):
        super().__init__(weights, rewards, seed, n_seed, **options)
        W = self.demo_weights
        self.full_mean = W.mean(0)
        std = W.std(0) if W.shape[0] > 1 else torch.ones(W.shape[1], dtype=DTYPE)
        self.full_scale = std.clamp_min(1e-6 * float(std.max().clamp_min(1e-12)))
        self.stage = "latent"
        self.n_stall = 0  # consecutive told search batches without improvement
        self.n_stalls = 0  # stalls so far (hand-overs or growths)
        self.n_expansions = 0  # told batches after which the full arm's domain grew (full_expand)
        self.full: BayesianOptimizer | None = None
        self.full_region: TrustRegion | None = None
        self.full_step: OneFifthStep | None = None  # full_search="es"
        self.full_dfo: SubspaceDFO | None = None  # full_search="dfo"
        self.n_full_restarts = 0  # subspaces of full_search="dfo" after the first
        # full_search="dfo": pending proposal id -> (kind, whether it is the search's planned point, subspace)
        self.full_kinds: dict[int, tuple[str, bool, int]] = {}
        self.full_arm: set[int] = set()  # ids of pending proposals made by the full-space arm
        self.arm_record = torch.zeros(2, 2, dtype=torch.long)  # [arm, (successes, failures)], ARMS order

    @classmethod
    def check_ranges(cls, options: dict) -> None:
        AdaptiveMIGPLVM.check_ranges(options)
        if options["design"] == "grow" and options["explore"] != "none":
            raise ValueError(f"option 'design' = 'grow' grows its own residual coordinates; it needs "
                             f"explore='none', got explore={options['explore']!r}")

    def warm_start(self, earlier: WarmStart) -> None:
        """As :meth:`AdaptiveMIGPLVM.warm_start`; with ``context_prior="seen"`` the context scale
        is :func:`seen_context_scale` of the earlier contexts."""
        if earlier.n_rollouts and self.options["context_prior"] == "seen":
            scale = seen_context_scale(earlier.contexts, earlier.context, earlier.context_scale)
            earlier = WarmStart(earlier.weights, earlier.rewards, earlier.contexts, earlier.context, scale,
                                earlier.first)
        super().warm_start(earlier)

    def reward_transform(self) -> str:
        """``"log"`` from scratch and ``"none"`` when warm-started from other contexts
        (``reward_transform="auto"``), else the option's value."""
        chosen = self.options["reward_transform"]
        if chosen != "auto":
            return chosen
        return "log" if self.earlier is None else "none"

    # ------------------------------------------------------------------ growing subspace
    def _new_directions(self) -> None:
        """The adaptive method's residual directions, or (``grow``) the demos' principal
        directions completed by the orthogonalised coordinate axes, with their scales."""
        if self.options["design"] != "grow":
            return super()._new_directions()
        Y = self.embedding.transform.transform(self.demo_weights)
        D = Y.shape[1]
        Vh, S, rank = _principal(Y)
        principal, scales = Vh[:rank].T, S[:rank] / max(Y.shape[0] - 1, 1) ** 0.5
        Q, _ = torch.linalg.qr(torch.cat([principal, torch.eye(D, dtype=DTYPE)], 1))
        complement = Q[:, principal.shape[1]:D]
        floor = Y.std(0).median().clamp_min(1e-9) if Y.shape[0] > 1 else torch.tensor(1.0, dtype=DTYPE)
        P = self.n_residual
        self.directions = torch.cat([principal, complement], 1)[:, :P].contiguous()
        self.scales = torch.cat([scales, floor.expand(D - principal.shape[1])])[:P].clamp_min(1e-9)

    def _grow(self) -> None:
        """P -> min(D, 2 P + grow_dims) residual coordinates; refit and carry everything over."""
        D = self.demo_weights.shape[1]
        self.n_residual = min(D, 2 * self.n_residual + self.options["grow_dims"])
        self.refit()
        if self.region is not None:
            self.region = TrustRegion(self.dim, failure_tolerance=self.options["failure_tolerance"])

    def seed_indices(self) -> torch.Tensor:
        """The seed proposals' demo indices: drawn with ``seed``, or (``seed_trials="best"``) the
        ``n_seed`` demos of highest reward, best first, ties in an order drawn with ``seed``."""
        drawn = super().seed_indices()  # also checks n_seed
        if self.options["seed_trials"] == "random":
            return drawn
        order = torch.randperm(self.demo_rewards.shape[0], generator=torch.Generator().manual_seed(self.seed))
        return order[torch.argsort(self.demo_rewards[order], descending=True, stable=True)][: self.n_seed]

    # ------------------------------------------------------------------ the full weight space
    def full_points(self, W: torch.Tensor) -> torch.Tensor:
        """Search points (M, D) of the full stage: weights W (M, D) in demo units."""
        return (W - self.full_mean) / self.full_scale

    def _demo_box(self) -> torch.Tensor:
        """(2, D) lower and upper corner of the demos' box in demo units."""
        U = self.full_points(self.demo_weights)
        return torch.stack([U.min(0).values, U.max(0).values])

    def _demo_subspace(self) -> torch.Tensor:
        """(D, k) the demos' k = ``latent_dim`` principal directions in demo units, each divided by
        the range of the demos' projections onto it (at most their rank)."""
        U = self.full_points(self.demo_weights)
        Vh, _, rank = _principal(U)
        V = Vh[:max(1, min(self.options["latent_dim"], rank))].T
        spread = (U @ V).max(0).values - (U @ V).min(0).values
        return V / spread.clamp_min(1e-9)

    @property
    def full_started(self) -> bool:
        """Whether the full arm has started (it starts the first time it is chosen)."""
        return self.full is not None or self.full_step is not None or self.full_dfo is not None

    def _start_full(self) -> None:
        """The full-space surrogate with every observation so far, its domain and trust region;
        or (``full_search="es"``) the evolution strategy's step."""
        if self.options["full_search"] == "es":
            self.full_step = OneFifthStep(self.options["full_step_init"])
            return
        if self.options["full_search"] == "dfo":
            self._start_dfo()
            return
        low, high = self._demo_box()
        margin = self.options["full_margin"] * (high - low)
        domain = torch.stack([low - margin, high + margin])
        own = self.full_points(self.obs_W)
        carried = own if self.earlier is None else torch.cat([self.full_points(self.earlier.weights), own])
        domain = torch.stack([torch.minimum(domain[0], carried.min(0).values),
                              torch.maximum(domain[1], carried.max(0).values)])
        o = self.options
        settings = {"kappa": o["kappa"], "seed": self.seed, "num_restarts": 4, "raw_samples": 512,
                    "fit_maxiter": o["full_fit_maxiter"] or None,
                    "subspace": self._demo_subspace() if o["full_kernel"] == "subspace" else None}
        if self.earlier is None:
            self.full = BayesianOptimizer(domain, refit_every=o["full_refit_every"], **settings)
        else:
            e = self.earlier
            self.full = ContextualOptimizer(domain, e.context, e.context_scale, **settings)
            self.full.observe(self.full_points(e.weights), self.target(e.rewards), e.contexts)
        if own.shape[0]:
            self.full.observe(own, self.target(self.obs_R))
        self.full_region = TrustRegion(domain.shape[1], length_init=o["full_length_init"],
                                       failure_tolerance=o["full_failure_tolerance"])

    def _expand_full(self) -> None:
        """Move each face of the full arm's domain that the incumbent lies on out by
        ``full_expand`` demo-box widths (at least to the incumbent)."""
        low, high = self.full.bounds
        u = self.full_points(self.obs_W[self.obs_R.argmax()][None])[0]
        demo_low, demo_high = self._demo_box()
        step = self.options["full_expand"] * (demo_high - demo_low).clamp_min(1e-6)
        edge = 1e-3 * (high - low)
        below, above = u <= low + edge, u >= high - edge
        if below.any() or above.any():
            self.full.widen(torch.stack([torch.where(below, torch.minimum(low - step, u), low),
                                         torch.where(above, torch.maximum(high + step, u), high)]))
            self.n_expansions += 1

    def _full_box(self) -> torch.Tensor:
        """(2, D) trust region of the full stage around the incumbent, in demo units."""
        low, width = self.full.bounds[0], self.full.bounds[1] - self.full.bounds[0]
        incumbent = self.full_points(self.obs_W[self.obs_R.argmax()][None])[0]
        model = self.full.model or self.full.fit()
        return low + width * self.full_region.box(((incumbent - low) / width).clamp(0, 1), lengthscales_of(model))

    def _start_dfo(self) -> None:
        """A subspace search through the run's incumbent; subspace j's basis is seeded by (seed, j)."""
        best, o = int(self.obs_R.argmax()), self.options
        directions = None
        if o["full_basis"] == "demos":
            directions = self._demo_subspace()[:, :o["full_dims"]]
        elif o["full_basis"] == "contexts" and self.earlier is not None:
            directions = self._context_directions()[:, :o["full_dims"]]
        self.full_dfo = SubspaceDFO(self.full_points(self.obs_W[best][None])[0], float(self.obs_R[best]),
                                    dims=o["full_dims"],
                                    radius=o["full_radius_init" if self.earlier is None else "warm_radius_init"],
                                    seed=_stream(self.seed, self.n_full_restarts, 1), directions=directions,
                                    start=o["full_start"])

    def _context_directions(self) -> torch.Tensor:
        """(D, r) orthonormal directions, in demo units, in which the earlier runs' best weights
        differ from context to context (r <= the number of earlier contexts - 1): where the best
        motion moves as the context moves."""
        e = self.earlier
        _, index = torch.unique(e.contexts, dim=0, return_inverse=True)
        bests = torch.stack([e.weights[index == j][e.rewards[index == j].argmax()]
                             for j in range(int(index.max()) + 1)])
        Vh, _, rank = _principal(self.full_points(bests))
        return Vh[:rank].T

    def _dfo_points(self, n: int) -> list[tuple[torch.Tensor, str, bool]]:
        """n (point, kind, planned) of the subspace search: its planned point unless that is pending
        already, then points at its radius in random subspace directions seeded by (seed, id)."""
        search, chosen = self.full_dfo, []
        if not any(planned and j == self.n_full_restarts for _, planned, j in self.full_kinds.values()):
            chosen.append((*search.ask(), True))
        while len(chosen) < n:
            generator = torch.Generator().manual_seed(_stream(self.seed, self.n_proposed + len(chosen), 2))
            direction = torch.randn(search.dims, dtype=DTYPE, generator=generator)
            point = search.point(search.centre + search.radius * direction / direction.norm())
            chosen.append((point, "geometry", False))
        return chosen

    def _es_points(self, n: int) -> torch.Tensor:
        """(n, D) points u* + sigma N(0, I) around the incumbent u* in demo units; proposal k's
        draw is seeded by (seed, k), so it does not depend on the process or a state round trip."""
        incumbent = self.full_points(self.obs_W[self.obs_R.argmax()][None])[0]
        draws = [torch.randn(incumbent.shape[0], dtype=DTYPE,
                             generator=torch.Generator().manual_seed(self.seed * 1_000_003 + self.n_proposed + i))
                 for i in range(n)]
        return incumbent + self.full_step.sigma * torch.stack(draws)

    # ------------------------------------------------------------------ protocol
    def ask_limit(self) -> int | None:
        return super().ask_limit() if self.stage == "latent" else None

    @property
    def _thompson(self) -> bool:
        """Whether Thompson sampling picks the arm (rather than a stall rule)."""
        return self.options["design"] == "portfolio" and self.options["allocation"] == "thompson"

    def _draw_arm(self) -> str:
        """Thompson sampling: the arm whose Beta(1 + successes, 1 + failures) draw is larger (the
        full arm's failures counted from ``full_prior``, or ``warm_full_prior`` when warm-started)."""
        rng = np.random.default_rng([self.seed, self.n_proposed])
        successes, failures = self.arm_record.unbind(1)
        prior = np.array([0, self.options["warm_full_prior" if self.earlier is not None else "full_prior"]])
        draws = rng.beta(1 + successes.numpy(), 1 + failures.numpy() + prior)
        return ARMS[int(draws.argmax())]

    def _propose(self, n: int, pending: list[Proposal]):
        seeds_done = not self.seed_queue.numel() and not self.first_queue.shape[0]
        if self._thompson and seeds_done and self.obs_W.shape[0] >= 2:
            self.stage = self._draw_arm()
            if self.stage == "full" and not self.full_started:
                self._start_full()
        if self.stage == "latent":
            return super()._propose(n, pending)
        if self.full_step is not None:
            points = self._es_points(n)
        elif self.full_dfo is not None:
            chosen = self._dfo_points(n)
            points = torch.stack([u for u, _, _ in chosen])
            self.full_kinds |= {self.n_proposed + i: (kind, planned, self.n_full_restarts)
                                for i, (_, kind, planned) in enumerate(chosen)}
        else:
            waiting = [self.full_points(p.weights[None])[0] for p in pending]
            points = self.full.suggest(n, torch.stack(waiting) if waiting else None, bounds=self._full_box())
        weights = self.full_mean + self.full_scale * points
        if self.options["design"] == "portfolio":  # the latent arm keeps every observation
            for i, w in enumerate(weights):
                self.pending_points[self.n_proposed + i] = self.points_of(w[None])[0]
        self.full_arm |= {self.n_proposed + i for i in range(n)}
        return [(w, u, "search") for w, u in zip(weights, points)]

    def _observe(self, proposals: list[Proposal], rewards: torch.Tensor) -> None:
        best_before = float(self.obs_R.max()) if self.obs_R.numel() else None
        searched = torch.tensor([p.phase == "search" for p in proposals])
        by_full = torch.tensor([p.id in self.full_arm for p in proposals])
        self.full_arm -= {p.id for p in proposals}
        if self.stage == "latent" or self.options["design"] == "portfolio":
            super()._observe(proposals, rewards)
        else:
            for p in proposals:
                self.pending_points.pop(p.id, None)
            self.obs_W = torch.cat([self.obs_W, torch.stack([p.weights for p in proposals])])
            self.obs_R = torch.cat([self.obs_R, rewards])
        mine = searched & by_full  # the full arm's search proposals
        if self.full is not None:
            self.full.observe(self.full_points(self.obs_W[-len(proposals):]), self.target(rewards))
            if best_before is not None and mine.any():
                self.full_region.update(best_before, rewards[mine])
                if self.full_region.expired:
                    self.full_region.restart()
            if self.options["full_expand"] > 0:
                self._expand_full()
        if self.full_step is not None and best_before is not None and mine.any():
            self.full_step.update(improves(best_before, rewards[mine]))
            if self.full_step.expired:
                self.full_step.restart()
        dfo_made = [self.full_kinds.pop(p.id, None) for p in proposals]  # (kind, planned, subspace) or None
        dfo_steps = torch.tensor([m is not None and m[0] == "step" for m in dfo_made])
        if self.full_dfo is not None:
            for p, reward, m in zip(proposals, rewards, dfo_made):
                if m is not None and m[2] == self.n_full_restarts:  # not a point of an earlier subspace
                    self.full_dfo.tell(self.full_points(p.weights[None])[0], float(reward), planned=m[1])
            if self.full_dfo.expired:
                self.n_full_restarts += 1
                self._start_dfo()
        if best_before is None or not searched.any():
            return
        for arm, made in enumerate((searched & ~by_full, mine)):
            if made.any():
                success = improves(best_before, rewards[made])
                if success or arm == 0 or self.full_dfo is None or (dfo_steps & made).any():
                    self.arm_record[arm, 0 if success else 1] += 1
        if self._thompson:
            return
        improved = improves(best_before, rewards[searched])
        self.n_stall = 0 if improved else self.n_stall + 1
        if self.n_stall < self.options["stall"]:
            return
        design = self.options["design"]
        if design == "portfolio":
            if not self.full_started:
                self._start_full()
            self.stage = "full" if self.stage == "latent" else "latent"
        elif self.stage == "full":
            return
        elif design == "handover":
            self._start_full()
            self.stage = "full"
        elif self.n_residual < self.demo_weights.shape[1]:
            self._grow()
        else:
            return
        self.n_stall, self.n_stalls = 0, self.n_stalls + 1

    # ------------------------------------------------------------------ state
    def _state(self) -> dict:
        state = {**super()._state(), "stage": self.stage, "n_stall": self.n_stall, "n_stalls": self.n_stalls,
                 "n_expansions": self.n_expansions, "n_residual": self.n_residual, "full_arm": sorted(self.full_arm),
                 "arm_record": self.arm_record}
        if self.full is not None:
            state["full"] = self.full.state_dict()
            state["full_region"] = self.full_region.state_dict()
        if self.full_step is not None:
            state["full_step"] = self.full_step.state_dict()
        if self.full_dfo is not None:
            state["full_dfo"] = self.full_dfo.state_dict()
            state["n_full_restarts"] = self.n_full_restarts
            state["full_kinds"] = {i: list(m) for i, m in self.full_kinds.items()}
        return state

    def _load_state(self, state: dict) -> None:
        self.n_residual = int(state["n_residual"])
        super()._load_state(state)
        self.stage, self.n_stall, self.n_stalls = state["stage"], int(state["n_stall"]), int(state["n_stalls"])
        self.n_expansions = int(state.get("n_expansions", 0))
        self.full_arm = {int(i) for i in state.get("full_arm", [])}
        self.arm_record = state.get("arm_record", torch.zeros(2, 2, dtype=torch.long)).clone()
        self.full = optimizer_from_state_dict(state["full"]) if "full" in state else None
        self.full_region = TrustRegion.from_state_dict(state["full_region"]) if "full" in state else None
        self.full_step = OneFifthStep.from_state_dict(state["full_step"]) if "full_step" in state else None
        self.full_dfo = SubspaceDFO.from_state_dict(state["full_dfo"]) if "full_dfo" in state else None
        self.n_full_restarts = int(state.get("n_full_restarts", 0))
        self.full_kinds = {int(i): (str(kind), bool(planned), int(j))
                           for i, (kind, planned, j) in state.get("full_kinds", {}).items()}
