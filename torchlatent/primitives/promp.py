"""Probabilistic Movement Primitives (paper Sec. II-A, Eqs. 1-2).

A trajectory z_t in R^r over phase s_t in [0, 1] is z_t = Psi_t^T w + eps_z with
Psi_t^T = I_r (x) Phi_t^T (Eq. 1), Phi_t the ``n_basis`` normalized Gaussian basis functions
with centres spread uniformly over [0, 1]. Weight layout: all basis weights of DoF 0, then of
DoF 1, ..., i.e. ``w.reshape(r, n_basis)[j]`` are the weights of DoF j (D = r * n_basis).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from torchlatent._checks import DTYPE, as_tensor, check_positive_int


def phase_basis(n_steps: int, n_basis: int, width: float) -> torch.Tensor:
    """Normalized Gaussian basis Phi on ``n_steps`` phases uniformly spread over [0, 1].

    phi_i(s) = exp(-(s - c_i)^2 / (2 width^2)), Phi_i(s) = phi_i(s) / sum_j phi_j(s).

    Returns:
        (n_steps, n_basis) tensor whose rows sum to one.
    """
    return basis_at(torch.linspace(0.0, 1.0, n_steps, dtype=DTYPE), n_basis, width)


def basis_at(phase: torch.Tensor, n_basis: int, width: float) -> torch.Tensor:
    """The normalized Gaussian basis of :func:`phase_basis` at given phases (K,): (K, n_basis)."""
    centres = torch.linspace(0.0, 1.0, n_basis, dtype=DTYPE)
    log_phi = -0.5 * ((phase[:, None] - centres[None, :]) / width) ** 2
    return torch.softmax(log_phi, dim=-1)


class ProMP:
    """Probabilistic movement primitive with a normalized Gaussian basis over phase.

    Args:
        n_basis: basis functions per DoF (paper: 11).
        width: standard deviation of each Gaussian in phase units; default: the centre spacing
            1 / (n_basis - 1).
        ridge: Tikhonov term added to Phi^T Phi in the per-demonstration least squares.

    Example:
        >>> promp = ProMP(n_basis=11)
        >>> W = promp.fit(demos)              # demos (N, T, r) -> W (N, r * 11)
        >>> mean_path = promp.trajectory(promp.mu_w, n_steps=200)   # (200, r)
    """

    def __init__(self, n_basis: int = 11, width: float | None = None, ridge: float = 1e-10):
        self.n_basis = check_positive_int(n_basis, "n_basis", minimum=2)
        self.width = 1.0 / (self.n_basis - 1) if width is None else float(width)
        if not self.width > 0 or not math.isfinite(self.width):
            raise ValueError(f"width must be a positive number, got {width!r}")
        if not ridge >= 0:
            raise ValueError(f"ridge must be >= 0, got {ridge!r}")
        self.ridge = float(ridge)
        self.n_dof: int | None = None
        self.mu_w: torch.Tensor | None = None
        self.Sigma_w: torch.Tensor | None = None
        self.Sigma_z: torch.Tensor | None = None

    @property
    def n_weights(self) -> int:
        """D = r * n_basis."""
        self._require_fit()
        return self.n_dof * self.n_basis

    def basis(self, n_steps: int) -> torch.Tensor:
        """Phi on ``n_steps`` uniformly spaced phases: (n_steps, n_basis)."""
        return phase_basis(check_positive_int(n_steps, "n_steps", minimum=2), self.n_basis, self.width)

    def fit(self, trajectories) -> torch.Tensor:
        """Fit weights per demonstration and the ML weight distribution (Eqs. 1-2).

        Args:
            trajectories: (N, T, r) tensor, or a sequence of N (T_n, r) tensors of different
                lengths; each is mapped to phase [0, 1] over its own length.

        Returns:
            W: (N, r * n_basis) least-squares weights. Also stores ``mu_w`` (D,), ``Sigma_w``
            (D, D) and ``Sigma_z`` (r, r), the maximum-likelihood estimates.
        """
        W, resid = self._least_squares(trajectories)
        self.n_dof = resid.shape[1]
        self.mu_w = W.mean(0)
        centred = W - self.mu_w
        self.Sigma_w = centred.T @ centred / W.shape[0]
        self.Sigma_z = resid.T @ resid / resid.shape[0]
        return W

    def weights(self, trajectories) -> torch.Tensor:
        """Least-squares weights (N, D) of trajectories, leaving the fitted distribution as it is."""
        W, resid = self._least_squares(trajectories)
        if self.n_dof is not None and resid.shape[1] != self.n_dof:
            raise ValueError(f"trajectories have {resid.shape[1]} DoF, the ProMP was fitted to {self.n_dof}")
        return W

    def _least_squares(self, trajectories) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-demo ridge least squares: weights (N, D) and stacked residuals (sum T_n, r)."""
        demos = as_demo_list(trajectories, "trajectories")
        weights, residuals = [], []
        for i, demo in enumerate(demos):
            phi = self.basis(demo.shape[0])
            gram = phi.T @ phi + self.ridge * torch.eye(self.n_basis, dtype=DTYPE)
            coeffs = torch.cholesky_solve(phi.T @ demo, torch.linalg.cholesky(gram))  # (n_basis, r)
            resid = demo - phi @ coeffs
            if not (torch.isfinite(coeffs).all() and torch.isfinite(resid).all()):
                raise ValueError(f"trajectories[{i}] has values too large to fit (float64 overflow)")
            weights.append(coeffs.T.reshape(-1))
            residuals.append(resid)
        return torch.stack(weights), torch.cat(residuals)

    def trajectory(self, weights, n_steps: int) -> torch.Tensor:
        """Mean trajectory Psi^T w for weights (..., D): returns (..., n_steps, r)."""
        self._require_fit()
        w = as_tensor(weights, "weights")
        if w.dim() == 0 or w.shape[-1] != self.n_weights:
            raise ValueError(f"weights must have last dimension {self.n_weights}, got shape {tuple(w.shape)}")
        coeffs = w.reshape(*w.shape[:-1], self.n_dof, self.n_basis)
        return torch.einsum("tf,...rf->...tr", self.basis(n_steps), coeffs)

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Draw ``n`` weight vectors from N(mu_w, Sigma_w): returns (n, D)."""
        self._require_fit()
        n = check_positive_int(n, "n")
        chol = _psd_cholesky(self.Sigma_w)
        eps = torch.randn(n, self.n_weights, dtype=DTYPE, generator=generator)
        return self.mu_w + eps @ chol.T

    def condition(self, t, y, Sigma_y=None, dims=None) -> "ProMP":
        """The ProMP conditioned on passing through ``y`` at phase ``t`` (Paraschos et al. 2013, Sec. 2.2).

        With H (M, D) stacking the rows Psi_t^T of the constrained DoFs at every via-point,

            L = Sigma_w H^T (Sigma_y + H Sigma_w H^T)^-1,
            mu_w' = mu_w + L (y - H mu_w),    Sigma_w' = Sigma_w - L H Sigma_w,

        i.e. the Gaussian posterior of w given y = H w + eps, eps ~ N(0, Sigma_y); several
        via-points at once equal conditioning on them one after the other.

        Args:
            t: phase in [0, 1], or (K,) phases of K via-points.
            y: (m,) position, or (K, m): one per via-point; m = len(dims).
            Sigma_y: None (exact via-points), a variance, an (m, m) covariance shared by the
                via-points, or (K, m, m).
            dims: the DoFs y constrains (default: all r).

        Returns:
            A new ProMP (``Sigma_z`` and basis unchanged).

        Example:
            >>> via = promp.condition(0.5, torch.tensor([0.55, 0.05, 0.02]), Sigma_y=1e-6)
            >>> path = via.trajectory(via.mu_w, 150)     # passes (0.55, 0.05, 0.02) at mid-motion
        """
        self._require_fit()
        t = as_tensor(t, "t", ndim=(0, 1)).reshape(-1)
        if ((t < 0) | (t > 1)).any():
            raise ValueError(f"t must lie in [0, 1], got {t.tolist()}")
        dims = list(range(self.n_dof)) if dims is None else [int(d) for d in dims]
        if not dims or len(set(dims)) != len(dims) or not all(0 <= d < self.n_dof for d in dims):
            raise ValueError(f"dims must list distinct DoFs in [0, {self.n_dof}), got {dims}")
        k, m = t.shape[0], len(dims)
        y = as_tensor(y, "y", ndim=(1, 2))
        if tuple(y.shape) not in ((k, m), (m,) if k == 1 else (k, m)):
            raise ValueError(f"y must have shape ({k}, {m}){f' or ({m},)' if k == 1 else ''} for {k} "
                             f"via-point(s) on dims {dims}, got {tuple(y.shape)}")
        phi = basis_at(t, self.n_basis, self.width)  # (K, F)
        H = torch.zeros(k, m, self.n_weights, dtype=DTYPE)
        for i, d in enumerate(dims):
            H[:, i, d * self.n_basis:(d + 1) * self.n_basis] = phi
        H = H.reshape(k * m, -1)
        S = H @ self.Sigma_w @ H.T + _via_covariance(Sigma_y, k, m)
        chol, info = torch.linalg.cholesky_ex(S)
        if info != 0 or chol.diagonal().min() ** 2 <= 1e-12 * S.diagonal().max():
            raise ValueError("Sigma_y: the via-points leave Sigma_y + H Sigma_w H^T singular "
                             "(the demos do not vary there); pass a positive Sigma_y")
        gain = torch.cholesky_solve(H @ self.Sigma_w, chol).T  # L = Sigma_w H^T S^-1: (D, M)
        conditioned = ProMP.from_state_dict(self.state_dict())
        conditioned.mu_w = self.mu_w + gain @ (y.reshape(-1) - H @ self.mu_w)
        Sigma_w = self.Sigma_w - gain @ H @ self.Sigma_w
        conditioned.Sigma_w = 0.5 * (Sigma_w + Sigma_w.T)
        return conditioned

    def log_prob(self, trajectory) -> torch.Tensor:
        """Log density of a trajectory under Eq. 2, summed over its time steps.

        p(z_t) = N(z_t | Psi_t^T mu_w, Sigma_z + Psi_t^T Sigma_w Psi_t), steps taken independent.

        Args:
            trajectory: (..., T, r).

        Returns:
            (...) log densities.
        """
        self._require_fit()
        z = as_tensor(trajectory, "trajectory")
        if z.dim() < 2 or z.shape[-1] != self.n_dof:
            raise ValueError(f"trajectory must have shape (..., T, {self.n_dof}), got {tuple(z.shape)}")
        phi = self.basis(z.shape[-2])  # (T, F)
        mean = self.trajectory(self.mu_w, z.shape[-2])  # (T, r)
        eye = torch.eye(self.n_dof, dtype=DTYPE)
        psi = torch.einsum("rs,tf->trsf", eye, phi).reshape(phi.shape[0], self.n_dof, -1)  # (T, r, D)
        cov = self.Sigma_z + psi @ self.Sigma_w @ psi.transpose(-1, -2)
        cov = cov + 1e-12 * eye
        dist = torch.distributions.MultivariateNormal(mean, covariance_matrix=cov)
        return dist.log_prob(z).sum(-1)

    def state_dict(self) -> dict:
        """Settings and ML estimates, for :meth:`from_state_dict`."""
        return {"n_basis": self.n_basis, "width": self.width, "ridge": self.ridge, "n_dof": self.n_dof,
                "mu_w": self.mu_w, "Sigma_w": self.Sigma_w, "Sigma_z": self.Sigma_z}

    @classmethod
    def from_state_dict(cls, state: dict) -> "ProMP":
        """The ProMP saved by :meth:`state_dict`."""
        promp = cls(n_basis=state["n_basis"], width=state["width"], ridge=state["ridge"])
        for key in ("n_dof", "mu_w", "Sigma_w", "Sigma_z"):
            setattr(promp, key, state[key])
        return promp

    def _require_fit(self) -> None:
        if self.mu_w is None:
            raise RuntimeError("ProMP is not fitted: call fit(trajectories) first")


def _via_covariance(Sigma_y, k: int, m: int) -> torch.Tensor:
    """Block-diagonal (K m, K m) noise of K via-points from None, a variance, (m, m) or (K, m, m)."""
    if Sigma_y is None:
        return torch.zeros(k * m, k * m, dtype=DTYPE)
    cov = as_tensor(Sigma_y, "Sigma_y", ndim=(0, 2, 3))
    if cov.dim() == 0:
        cov = cov * torch.eye(m, dtype=DTYPE)
    if tuple(cov.shape) not in ((m, m), (k, m, m)):
        raise ValueError(f"Sigma_y must be a variance, ({m}, {m}) or ({k}, {m}, {m}), got shape {tuple(cov.shape)}")
    cov = cov.expand(k, m, m)
    if not torch.allclose(cov, cov.transpose(-1, -2)) or (torch.linalg.eigvalsh(cov) < 0).any():
        raise ValueError("Sigma_y must be symmetric positive semi-definite")
    return torch.block_diag(*cov)


def _psd_cholesky(matrix: torch.Tensor) -> torch.Tensor:
    jitter = 1e-12 * matrix.diagonal().mean().clamp_min(1e-12)
    eye = torch.eye(matrix.shape[0], dtype=matrix.dtype)
    for _ in range(8):
        chol, info = torch.linalg.cholesky_ex(matrix + jitter * eye)
        if info == 0:
            return chol
        jitter *= 100
    raise ValueError("Sigma_w is not positive semi-definite")


def as_demo_list(trajectories, name: str) -> list[torch.Tensor]:
    """Validate demonstrations given as (N, T, r) or a sequence of (T_n, r)."""
    if torch.is_tensor(trajectories) or not isinstance(trajectories, Sequence):
        stacked = as_tensor(trajectories, name, ndim=3)
        demos = list(stacked.unbind(0))
    else:
        demos = [as_tensor(d, f"{name}[{i}]", ndim=2) for i, d in enumerate(trajectories)]
    if not demos:
        raise ValueError(f"{name} is empty")
    n_dof = demos[0].shape[1]
    if n_dof == 0:
        raise ValueError(f"{name} must have at least one DoF (last dimension is 0)")
    for i, demo in enumerate(demos):
        if demo.shape[1] != n_dof:
            raise ValueError(f"{name}[{i}] has {demo.shape[1]} DoF, expected {n_dof} like {name}[0]")
        if demo.shape[0] < 2:
            raise ValueError(f"{name}[{i}] needs at least 2 time steps, got {demo.shape[0]}")
    return demos
