"""Derivative-free trust-region search with quadratic models in a random affine subspace.

The objective is maximised over x = x0 + V s, V (D, k) a random orthonormal basis seeded by the
caller, s in R^k. The centre s_c is the best point told so far. Each step fits a quadratic model
q(s) = c + g.s + s.H s / 2 of the rewards told so far, maximises it in the ball
||s - s_c|| <= Delta, and executes that step; the ratio rho of the achieved to the predicted gain
resizes Delta (Conn, Scheinberg & Vicente, "Introduction to derivative-free optimization", SIAM
2009, Alg. 10.1).

- The model interpolates the p = (k+1)(k+2)/2 told points nearest the centre; with fewer it is the
  interpolant whose Hessian has the least Frobenius norm (Powell, "Least Frobenius norm updating of
  quadratic models that satisfy interpolation conditions", Math. Program. 2004).
- The first 2k points are x0 +- Delta e_i (Powell's BOBYQA start, Cambridge NA report 2009/06), or
  with ``start="plus"`` the k points x0 + Delta e_i (BOBYQA's start with its fewest, n + 1,
  interpolation points): the first models are then linear, and the steps begin k executions sooner.
- A step with rho >= 0.7 that reaches the ball's edge doubles Delta. A step with rho < 0.1 halves
  Delta if k + 1 told points lie within 2 Delta of the centre, else the next point improves the
  model's geometry: s_c + Delta u along the direction u least covered by those points.
- The next point (``ask``) is planned once and kept until it is told; other points (a batch's
  or a parallel worker's) are told as unplanned: they enter the model and may move the centre,
  and only the planned one advances the start, the geometry step or the ratio test.
- Searching a random subspace of a few dimensions rather than all D is the randomised-subspace
  method of Cartis & Roberts ("Scalable subspace methods for derivative-free nonlinear
  least-squares optimization", Math. Program. 2023): the reward of a motion often depends on few
  directions of its weights (a target point has 3 coordinates), and a random k-D subspace with k
  above that number holds points as good as the whole space's (Wang et al., "Bayesian optimization
  in a billion dimensions via random embeddings", JAIR 2016).

Rewards are modelled as they are: a reward such as Eq. 18's -||p - c||^2 is smooth near its
maximum, which a quadratic model fits exactly where p is linear in the weights.

Example:
    >>> search = SubspaceDFO(x0, reward0, dims=6, radius=1.0, seed=0)
    >>> x, kind = search.ask()          # (D,) point; kind "start", "step" or "geometry"
    >>> search.tell(x, reward, planned=True)
    >>> search.expired                  # Delta fell below radius_min: restart elsewhere
"""

from __future__ import annotations

import math

import torch

from torchlatent._checks import DTYPE, as_tensor, check_positive_int

STARTS = ("both", "plus")


def trust_region_step(g: torch.Tensor, H: torch.Tensor, radius: float) -> torch.Tensor:
    """(k,) s minimising g.s + s.H s / 2 over ||s|| <= radius (Moré & Sorensen, SIAM J. Sci. Stat.
    Comput. 1983: s = -(H + lam I)^-1 g with lam >= max(0, -lambda_min(H)) found by bisection)."""
    eigenvalues, Q = torch.linalg.eigh((H + H.T) / 2)
    gq = Q.T @ g
    step = lambda lam: -(gq / (eigenvalues + lam))
    low = max(0.0, -float(eigenvalues[0])) + 1e-12 * (1 + float(eigenvalues.abs().max()))
    if float(eigenvalues[0]) > 0 and float(step(0.0).norm()) <= radius:
        return Q @ step(0.0)
    if float(step(low).norm()) <= radius:  # the hard case: g has (almost) no lowest-curvature part
        s = step(low)
        s[0] = 0.0
        extra = (radius**2 - float(s.norm()) ** 2) ** 0.5
        return Q @ s - math.copysign(extra, float(gq[0])) * Q[:, 0]
    high = low + float(gq.norm()) / radius + float(eigenvalues.abs().max())
    for _ in range(100):
        middle = (low + high) / 2
        low, high = (middle, high) if float(step(middle).norm()) > radius else (low, middle)
    return Q @ step(high)


def quadratic_model(Y: torch.Tensor, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(c, g (k,), H (k, k)) of the quadratic through the values f (m,) at m <= (k+1)(k+2)/2
    points Y (m, k) whose Hessian has the least Frobenius norm (Powell 2004's KKT system; with
    m = (k+1)(k+2)/2 points in general position, the one quadratic through them)."""
    m, k = Y.shape
    A = 0.5 * (Y @ Y.T) ** 2
    X = torch.cat([torch.ones(m, 1, dtype=Y.dtype), Y], 1)
    kkt = torch.cat([torch.cat([A, X], 1), torch.cat([X.T, torch.zeros(k + 1, k + 1, dtype=Y.dtype)], 1)])
    rhs = torch.cat([f, torch.zeros(k + 1, dtype=Y.dtype)])
    solution = torch.linalg.lstsq(kkt, rhs[:, None], driver="gelsd").solution[:, 0]
    lam, c, g = solution[:m], solution[m], solution[m + 1:]
    return c, g, (Y.T * lam) @ Y


class SubspaceDFO:
    """Maximise a reward over x0 + V s with quadratic-model trust-region steps (module docstring).

    Args:
        centre: (D,) the first centre x0, an executed point.
        reward: its reward.
        dims: k, the subspace's dimension (at most D).
        radius: the first trust-region radius Delta, in the units of x.
        radius_min: Delta below which the search has ``expired``.
        seed: seed of the basis V.
        directions: (D, m) linearly independent directions, m <= dims, that V's first m columns
            span (the rest random), or None: all random.
        start: the start points x0 +- Delta e_i (``both``) or x0 + Delta e_i (``plus``).
    """

    def __init__(self, centre, reward: float, dims: int = 6, radius: float = 1.0, radius_min: float = 1e-4,
                 seed: int = 0, directions=None, start: str = "both"):
        centre = as_tensor(centre, "centre", ndim=1)
        dims = check_positive_int(dims, "dims")
        if not (radius > 0 and radius_min > 0):
            raise ValueError(f"radius and radius_min must be > 0, got {radius!r} and {radius_min!r}")
        if start not in STARTS:
            raise ValueError(f"start must be one of {STARTS}, got {start!r}")
        k = min(dims, centre.shape[0])
        generator = torch.Generator().manual_seed(int(seed))
        draws = torch.randn(centre.shape[0], k, generator=generator, dtype=DTYPE)
        if directions is not None:
            directions = as_tensor(directions, "directions", ndim=2)
            if directions.shape[0] != centre.shape[0] or directions.shape[1] > k:
                raise ValueError(f"directions must be (D={centre.shape[0]}, m <= {k}), got {tuple(directions.shape)}")
            if int(torch.linalg.matrix_rank(directions)) < directions.shape[1]:
                raise ValueError("directions must be linearly independent columns")
            draws = torch.cat([directions, draws[:, directions.shape[1]:]], 1)
        self.basis = torch.linalg.qr(draws)[0]
        self.origin = centre.clone()
        self.radius, self.radius_min = float(radius), float(radius_min)
        self.S = torch.zeros(1, k, dtype=DTYPE)  # told points, subspace coordinates
        self.R = torch.tensor([_finite(reward)], dtype=DTYPE)
        signs = (1.0, -1.0) if start == "both" else (1.0,)
        self.queue = [sign * self.radius * e for e in torch.eye(k, dtype=DTYPE) for sign in signs]
        self.needs_geometry = False
        self.planned: dict | None = None  # the next point until it is told: s, kind, best, gain

    @property
    def dims(self) -> int:
        return self.basis.shape[1]

    @property
    def centre(self) -> torch.Tensor:
        """(k,) the best told point."""
        return self.S[self.R.argmax()]

    @property
    def expired(self) -> bool:
        return self.radius < self.radius_min

    def point(self, s: torch.Tensor) -> torch.Tensor:
        """(..., D) points x0 + V s of subspace coordinates s (..., k)."""
        return self.origin + s @ self.basis.T

    def coordinates(self, x: torch.Tensor) -> torch.Tensor:
        """(..., k) subspace coordinates of points x (..., D) of the subspace."""
        return (x - self.origin) @ self.basis

    def ask(self) -> tuple[torch.Tensor, str]:
        """The planned next point (D,) and its kind (``start``, ``step`` or ``geometry``); the same
        until it is told."""
        if self.planned is None:
            self.planned = self._plan()
        return self.point(self.planned["s"]), self.planned["kind"]

    def tell(self, x, reward: float, planned: bool = False) -> None:
        """Add the executed point x (D,) with its reward; ``planned``: x is the point of
        :meth:`ask` (a start point is used up, a step resizes the trust region)."""
        s = self.coordinates(as_tensor(x, "x", ndim=1))
        reward = _finite(reward)
        if planned:
            plan = self.planned
            if plan is None or not torch.allclose(s, plan["s"], atol=1e-9 * (1 + float(plan["s"].abs().max()))):
                raise ValueError("x is not the planned point of ask(); tell it with planned=False")
            self.planned = None
            if plan["kind"] == "start":
                self.queue.pop(0)
            elif plan["kind"] == "geometry":
                self.needs_geometry = False
            else:
                self._resize(plan, reward)
        self.S = torch.cat([self.S, s[None]])
        self.R = torch.cat([self.R, torch.tensor([reward], dtype=DTYPE)])

    def _plan(self) -> dict:
        if self.queue:
            return {"s": self.queue[0].clone(), "kind": "start"}
        centre = self.centre
        if self.needs_geometry:
            return {"s": centre + self.radius * self._least_covered(), "kind": "geometry"}
        c, g, H, scale = self._model()
        offset = trust_region_step(-g, -H, 1.0)
        gain = float(g @ offset + offset @ H @ offset / 2) * scale
        return {"s": centre + self.radius * offset, "kind": "step", "best": float(self.R.max()), "gain": gain,
                "reach": float(offset.norm())}

    def _resize(self, plan: dict, reward: float) -> None:
        """The ratio test of a told step."""
        ratio = (reward - plan["best"]) / plan["gain"] if plan["gain"] > 0 else -1.0
        if ratio >= 0.7 and plan["reach"] > 0.9:
            self.radius *= 2.0
        elif ratio < 0.1:
            near = ((self.S - self.centre).norm(dim=1) <= 2 * self.radius).sum()
            if int(near) >= self.dims + 1:
                self.radius /= 2.0
            else:
                self.needs_geometry = True

    def _model(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, float]:
        """The quadratic model (c, g, H) in the offsets from the centre in units of Delta, of the
        rewards in units of their spread ``scale``, from the p told points nearest the centre."""
        k = self.dims
        offsets = (self.S - self.centre) / self.radius
        nearest = offsets.norm(dim=1).argsort()[:(k + 1) * (k + 2) // 2]
        f = self.R[nearest] - self.R.max()
        scale = float(f.abs().max().clamp_min(1e-300))
        return (*quadratic_model(offsets[nearest], f / scale), scale)

    def _least_covered(self) -> torch.Tensor:
        """(k,) unit direction least spanned by the told points within 2 Delta of the centre."""
        offsets = (self.S - self.centre) / self.radius
        near = offsets[offsets.norm(dim=1) <= 2]
        return torch.linalg.eigh(near.T @ near)[1][:, 0]

    def state_dict(self) -> dict:
        plan = None if self.planned is None else {**self.planned, "s": self.planned["s"].clone()}
        return {"basis": self.basis.clone(), "origin": self.origin.clone(), "radius": self.radius,
                "radius_min": self.radius_min, "S": self.S.clone(), "R": self.R.clone(),
                "queue": [q.clone() for q in self.queue], "needs_geometry": self.needs_geometry, "planned": plan}

    @classmethod
    def from_state_dict(cls, state: dict) -> "SubspaceDFO":
        search = cls.__new__(cls)
        search.basis, search.origin = state["basis"].clone(), state["origin"].clone()
        search.radius, search.radius_min = float(state["radius"]), float(state["radius_min"])
        search.S, search.R = state["S"].clone(), state["R"].clone()
        search.queue = [q.clone() for q in state["queue"]]
        search.needs_geometry = bool(state["needs_geometry"])
        plan = state.get("planned")
        search.planned = None if plan is None else {**plan, "s": plan["s"].clone()}
        return search


def _finite(reward) -> float:
    reward = float(reward)
    if not math.isfinite(reward):
        raise ValueError(f"reward must be finite, got {reward!r}")
    return reward
