"""TuRBO's trust region (Eriksson et al., "Scalable Global Optimization via Local Bayesian
Optimization", NeurIPS 2019, Sec. 2), written from the paper's rules.

In the unit cube of a search box, the region is a box centred at the incumbent x* with side

    L_i = L * lambda_i / (prod_j lambda_j)^(1/d)        (lambda: the surrogate's ARD lengthscales)

clipped to the cube. After every told batch the search counts a success if its best reward
improves on the incumbent's R* by more than ``margin * |R*|``, a failure otherwise; tau_succ
consecutive successes double L (at most L_max), tau_fail consecutive failures halve it, and a
side below L_min ends the region (``expired``: the caller restarts). The paper's settings are the
defaults: L_init = 0.8, L_min = 2^-7, L_max = 1.6, tau_succ = 3, tau_fail = ceil(max(4, d) / q)
for batches of q.
"""

from __future__ import annotations

import math

import torch

from torchlatent._checks import DTYPE, as_tensor, check_positive_int


def improves(best_before: float, rewards: torch.Tensor, margin: float = 1e-3) -> bool:
    """Whether the best of ``rewards`` (n,) beats the incumbent's ``best_before`` by more than
    ``margin * |best_before|``: a trust region's success."""
    return bool(rewards.max() > best_before + margin * abs(best_before))


class TrustRegion:
    """Side length and success/failure counters of one trust region.

    Args:
        dim: d, the search space's dimension.
        batch: q, proposals per batch (sets the default failure tolerance).
        length_init, length_min, length_max: L_init, L_min, L_max (unit-cube units).
        success_tolerance: tau_succ.
        failure_tolerance: tau_fail; 0 means the paper's ceil(max(4, d) / q).
        margin: relative improvement that counts as a success.

    Example:
        >>> region = TrustRegion(dim=6)
        >>> box = region.box(centre, lengthscales)      # (2, 6) inside [0, 1]^6
        >>> region.update(best_before=-1e-3, rewards=torch.tensor([-5e-4]))
    """

    STATE = ("length", "n_success", "n_failure", "n_restarts")

    def __init__(self, dim: int, batch: int = 1, length_init: float = 0.8, length_min: float = 0.5**7,
                 length_max: float = 1.6, success_tolerance: int = 3, failure_tolerance: int = 0,
                 margin: float = 1e-3):
        self.dim = check_positive_int(dim, "dim")
        batch = check_positive_int(batch, "batch")
        if not 0 < length_min <= length_init <= length_max:
            raise ValueError(f"need 0 < length_min <= length_init <= length_max, got {length_min}, "
                             f"{length_init}, {length_max}")
        if margin < 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.length_init, self.length_min, self.length_max = float(length_init), float(length_min), float(length_max)
        self.success_tolerance = check_positive_int(success_tolerance, "success_tolerance")
        failure_tolerance = check_positive_int(failure_tolerance, "failure_tolerance", minimum=0)
        self.failure_tolerance = failure_tolerance or math.ceil(max(4, self.dim) / batch)
        self.margin = float(margin)
        self.length, self.n_success, self.n_failure, self.n_restarts = self.length_init, 0, 0, 0

    def update(self, best_before: float, rewards) -> bool:
        """Count the told batch ``rewards`` (n,) against the incumbent's ``best_before``; resize.

        Returns:
            whether the batch was a success.
        """
        success = improves(best_before, as_tensor(rewards, "rewards", ndim=1), self.margin)
        self.n_success, self.n_failure = (self.n_success + 1, 0) if success else (0, self.n_failure + 1)
        if self.n_success == self.success_tolerance:
            self.length, self.n_success = min(2.0 * self.length, self.length_max), 0
        if self.n_failure == self.failure_tolerance:
            self.length, self.n_failure = self.length / 2.0, 0
        return success

    @property
    def expired(self) -> bool:
        """The side has shrunk below L_min: time to restart."""
        return self.length < self.length_min

    def restart(self) -> None:
        """A fresh region of side L_init (the caller chooses its new centre)."""
        self.length, self.n_success, self.n_failure = self.length_init, 0, 0
        self.n_restarts += 1

    def box(self, centre, lengthscales=None) -> torch.Tensor:
        """(2, d) region in the unit cube around ``centre`` (d,), sides shaped by ``lengthscales``
        (d,) (None: a cube of side L)."""
        centre = as_tensor(centre, "centre", ndim=1)
        if centre.shape[0] != self.dim:
            raise ValueError(f"centre must have {self.dim} entries, got {centre.shape[0]}")
        weights = torch.ones(self.dim, dtype=DTYPE)
        if lengthscales is not None:
            lengthscales = as_tensor(lengthscales, "lengthscales", ndim=1)
            if lengthscales.shape[0] != self.dim or not (lengthscales > 0).all():
                raise ValueError(f"lengthscales must be {self.dim} positive numbers")
            weights = lengthscales / lengthscales.log().mean().exp()
        half = 0.5 * self.length * weights
        return torch.stack([(centre - half).clamp(0.0, 1.0), (centre + half).clamp(0.0, 1.0)])

    def state_dict(self) -> dict:
        """Settings and counters; :meth:`from_state_dict` rebuilds the same region."""
        return {"dim": self.dim, "length_init": self.length_init, "length_min": self.length_min,
                "length_max": self.length_max, "success_tolerance": self.success_tolerance,
                "failure_tolerance": self.failure_tolerance, "margin": self.margin,
                **{k: getattr(self, k) for k in self.STATE}}

    @classmethod
    def from_state_dict(cls, state: dict) -> "TrustRegion":
        """The region saved by :meth:`state_dict`."""
        region = cls(state["dim"], 1, state["length_init"], state["length_min"], state["length_max"],
                     state["success_tolerance"], state["failure_tolerance"], state["margin"])
        for key in cls.STATE:
            setattr(region, key, state[key])
        return region


def lengthscales_of(model) -> torch.Tensor:
    """(d,) ARD lengthscales of a BoTorch/GPyTorch GP's kernel (inside a ScaleKernel or not; of a
    product or sum of kernels, e.g. the contextual GP's k_x k_c or a subspace kernel's residual
    term plus latent term, those of its first term, the points')."""
    kernel = model.covar_module
    while not kernel.has_lengthscale:
        kernel = kernel.kernels[0] if hasattr(kernel, "kernels") else kernel.base_kernel
    return kernel.lengthscale.detach().reshape(-1)
