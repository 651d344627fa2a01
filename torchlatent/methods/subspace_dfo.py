"""Derivative-free trust-region search with quadratic models in a random affine subspace.

The objective is maximised over x = x0 + V s, V (D, k) a random orthonormal basis seeded by the
caller, s in R^k. Each step fits a quadratic model q(s) = c + g.s + s.H s / 2 of the rewards
told so far, minimises -q in the ball ||s - s_c|| <= Delta around the centre s_c, and executes
that step; the ratio rho of the achieved to the predicted gain moves the centre and resizes Delta
(Conn, Scheinberg & Vicente, "Introduction to derivative-free optimization", SIAM 2009, Alg. 10.1).

- The model interpolates the p = (k+1)(k+2)/2 told points nearest the centre; with fewer it is the
  interpolant whose Hessian has the least Frobenius norm (Powell, "Least Frobenius norm updating of
  quadratic models that satisfy interpolation conditions", Math. Program. 2004).
- The first 2k points are s_c +- Delta e_i (Powell's BOBYQA start, Cambridge NA report 2009/06).
- A step with rho < 0.1 halves Delta if k + 1 told points lie within 2 Delta of the centre, else
  the next point improves the model's geometry: s_c + Delta u along the direction u least covered
  by those points.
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
    >>> search.tell(x, reward)
    >>> search.expired                  # Delta fell below radius_min: restart elsewhere
"""

from __future__ import annotations

import torch

from torchlatent._checks import DTYPE, as_tensor, check_positive_int

KINDS = ("start", "step", "geometry")


def trust_region_step(g: torch.Tensor, H: torch.Tensor, radius: float) -> torch.Tensor:
    """(k,) s minimising g.s + s.H s / 2 over ||s|| <= radius (Moré & Sorensen, SIAM J. Sci. Stat.
    Comput. 1983: s = -(H + lam I)^-1 g with lam >= max(0, -lambda_min(H)) found by bisection)."""
    eigenvalues, Q = torch.linalg.eigh((H + H.T) / 2)
    gq = Q.T @ g
    step = lambda lam: -(gq / (eigenvalues + lam))
    low = max(0.0, -float(eigenvalues[0])) + 1e-12 * (1 + float(eigenvalues.abs().max()))
    if float(eigenvalues[0]) > 0 and float(step(0.0).norm()) <= radius:
        return Q @ step(0.0)
    if float(step(low).norm()) <= radius:  # the hard case: the step along the lowest curvature
        s = step(low)
        extra = (radius**2 - float(s.norm()) ** 2) ** 0.5
        return Q @ s + extra * Q[:, 0]
    high = low + float(gq.norm()) / radius + float(eigenvalues.abs().max())
    for _ in range(100):
        middle = (low + high) / 2
        low, high = (middle, high) if float(step(middle).norm()) > radius else (low, middle)
    return Q @ step(high)


def quadratic_model(Y: torch.Tensor, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(c, g (k,), H (k, k)) of the quadratic through the values f (m,) at the points Y (m, k),
    least Frobenius norm of H where m < (k+1)(k+2)/2 (Powell 2004's KKT system), least squares
    where m is larger."""
    m, k = Y.shape
    if m > (k + 1) * (k + 2) // 2:
        rows, cols = torch.triu_indices(k, k)
        quadratic = Y[:, rows] * Y[:, cols] * torch.where(rows == cols, 0.5, 1.0).to(Y)
        coef = torch.linalg.lstsq(torch.cat([torch.ones(m, 1, dtype=Y.dtype), Y, quadratic], 1), f[:, None],
                                  driver="gelsd").solution[:, 0]
        H = torch.zeros(k, k, dtype=Y.dtype)
        H[rows, cols] = coef[k + 1:]
        return coef[0], coef[1:k + 1], H + torch.triu(H, 1).T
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
    """

    def __init__(self, centre, reward: float, dims: int = 6, radius: float = 1.0, radius_min: float = 1e-4,
                 seed: int = 0):
        centre = as_tensor(centre, "centre", ndim=1)
        dims = check_positive_int(dims, "dims")
        if not (radius > 0 and radius_min > 0):
            raise ValueError(f"radius and radius_min must be > 0, got {radius!r} and {radius_min!r}")
        k = min(dims, centre.shape[0])
        generator = torch.Generator().manual_seed(int(seed))
        self.basis = torch.linalg.qr(torch.randn(centre.shape[0], k, generator=generator, dtype=DTYPE))[0]
        self.origin = centre.clone()
        self.radius, self.radius_min = float(radius), float(radius_min)
        self.S = torch.zeros(1, k, dtype=DTYPE)  # told points, subspace coordinates
        self.R = torch.tensor([float(reward)], dtype=DTYPE)
        self.queue = [sign * self.radius * e for e in torch.eye(k, dtype=DTYPE) for sign in (1.0, -1.0)]
        self.needs_geometry = False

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
        """The next point (D,) to execute, and its kind (``start``, ``step`` or ``geometry``)."""
        if self.queue:
            return self.point(self.centre + self.queue[0]), "start"
        if self.needs_geometry:
            return self.point(self.centre + self.radius * self._least_covered()), "geometry"
        c, g, H = self._model()
        return self.point(self.centre + self.radius * trust_region_step(-g, -H, 1.0)), "step"

    def tell(self, x, reward: float) -> None:
        """Add the executed point x (D,) with its reward; a ``step`` resizes the trust region."""
        s = self.coordinates(as_tensor(x, "x", ndim=1))
        planned, kind = self.ask()
        planned = self.coordinates(planned)
        is_planned = bool(torch.allclose(s, planned, atol=1e-9 * (1 + float(planned.abs().max()))))
        best = float(self.R.max())
        if is_planned and kind == "step":
            c, g, H = self._model()
            offset = (s - self.centre) / self.radius
            predicted = float(g @ offset + offset @ H @ offset / 2) * self._scale
            ratio = (float(reward) - best) / predicted if predicted > 0 else -1.0
            if ratio >= 0.7 and float(offset.norm()) > 0.9:
                self.radius *= 2.0
            elif ratio < 0.1:
                near = ((self.S - self.centre).norm(dim=1) <= 2 * self.radius).sum()
                if int(near) >= self.dims + 1:
                    self.radius /= 2.0
                else:
                    self.needs_geometry = True
        elif is_planned and kind == "geometry":
            self.needs_geometry = False
        elif is_planned and kind == "start":
            self.queue.pop(0)
        self.S = torch.cat([self.S, s[None]])
        self.R = torch.cat([self.R, torch.tensor([float(reward)], dtype=DTYPE)])

    def _model(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The quadratic model (c, g, H) in the offsets from the centre in units of Delta, of the
        rewards in units of their spread (``_scale``), from the p told points nearest the centre."""
        k = self.dims
        offsets = (self.S - self.centre) / self.radius
        nearest = offsets.norm(dim=1).argsort()[:(k + 1) * (k + 2) // 2]
        f = self.R[nearest] - self.R.max()
        self._scale = float(f.abs().max().clamp_min(1e-300))
        return quadratic_model(offsets[nearest], f / self._scale)

    def _least_covered(self) -> torch.Tensor:
        """(k,) unit direction least spanned by the told points within 2 Delta of the centre."""
        offsets = (self.S - self.centre) / self.radius
        near = offsets[offsets.norm(dim=1) <= 2]
        return torch.linalg.eigh(near.T @ near)[1][:, 0]

    def state_dict(self) -> dict:
        return {"basis": self.basis, "origin": self.origin, "radius": self.radius, "radius_min": self.radius_min,
                "S": self.S, "R": self.R, "queue": [q.clone() for q in self.queue],
                "needs_geometry": self.needs_geometry}

    @classmethod
    def from_state_dict(cls, state: dict) -> "SubspaceDFO":
        search = cls.__new__(cls)
        search.basis, search.origin = state["basis"].clone(), state["origin"].clone()
        search.radius, search.radius_min = float(state["radius"]), float(state["radius_min"])
        search.S, search.R = state["S"].clone(), state["R"].clone()
        search.queue = [q.clone() for q in state["queue"]]
        search.needs_geometry = bool(state["needs_geometry"])
        return search
