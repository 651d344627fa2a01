"""MI weighting of ProMP weights as one reversible transform (paper Sec. III, Eqs. 15-17).

    Y_MI = (W - mean(W)) / sigma * f / s,        W = Y_MI * s / f * sigma + mean(W)   (where f_d > 0)

f_d = M_d^p with p = 1/2 (``"sqrt"``, Eq. 15: the likelihood term of dimension d raised to the
power M_d), p = 1 (``"linear"``, Eq. 17 as printed), p = 2 (``"square"``) or f_d = 1 (``"none"``,
the plain GPLVM), with M = MI(W, R) (``relevance="mi"``) or the inverse ARD lengthscales of a GP
from W to R (``"ard"``, :func:`torchlatent.relevance.ard.ard_relevance`), floored at
``mi_floor * max(M)``. sigma is 1 (``normalisation="global"``, the paper's raw weights) or each
column's standard deviation (``"column"``); s is one scalar that gives Y_MI unit RMS. A dimension
with f_d = 0 carries no information in Y_MI and is restored at the mean of W.
"""

from __future__ import annotations

import torch

from torchlatent._checks import as_tensor, check_choice
from torchlatent.relevance.ard import ard_relevance
from torchlatent.relevance.mi import mutual_information

POWERS = {"sqrt": 0.5, "linear": 1.0, "square": 2.0, "none": 0.0}
WEIGHTINGS = tuple(POWERS)
RELEVANCES = ("mi", "ard")
NORMALISATIONS = ("global", "column")


class MIWeighting:
    """Column weights of W by their mutual information with the reward, and their inverse.

    Args:
        weighting: ``"sqrt"`` (default, Eq. 15), ``"linear"`` (Eq. 17), ``"square"`` or ``"none"``.
        mi_floor: every M_d is raised to at least ``mi_floor * max(M)`` so that no weight is
            frozen at the mean by a noisy zero estimate; 0 disables the floor.
        mi_options: keyword arguments of :func:`torchlatent.mutual_information`.
        relevance: ``"mi"`` (default) or ``"ard"``, what M is (module docstring).
        normalisation: ``"global"`` (default) or ``"column"``, what sigma is (module docstring).

    Example:
        >>> weighting = MIWeighting("sqrt").fit(W, R)      # W (N, D), R (N,)
        >>> Y = weighting.transform(W)                      # (N, D), unit RMS
        >>> torch.allclose(weighting.untransform(Y), W)     # True where every f_d > 0
    """

    STATE = ("mi", "factors", "mean", "scale")

    def __init__(self, weighting: str = "sqrt", mi_floor: float = 0.05, mi_options: dict | None = None,
                 relevance: str = "mi", normalisation: str = "global"):
        self.weighting = check_choice(weighting, "weighting", WEIGHTINGS)
        if not 0.0 <= mi_floor <= 1.0:
            raise ValueError(f"mi_floor must lie in [0, 1], got {mi_floor!r}")
        self.mi_floor = float(mi_floor)
        self.mi_options = dict(mi_options or {})
        self.relevance = check_choice(relevance, "relevance", RELEVANCES)
        self.normalisation = check_choice(normalisation, "normalisation", NORMALISATIONS)
        self.mi: torch.Tensor | None = None
        self.spread: torch.Tensor | None = None

    def fit(self, W, R) -> "MIWeighting":
        """M (D,) of (W, R), the factors f (D,), the mean (D,), sigma (D,) and the scale of W (N, D).

        Raises:
            ValueError: every M_d = 0 (e.g. constant rewards) while ``weighting`` uses the MI.
        """
        W = as_tensor(W, "W", ndim=2)
        R = as_tensor(R, "R", ndim=1)
        self.mi = ard_relevance(W, R) if self.relevance == "ard" else mutual_information(W, R, **self.mi_options)
        self.factors = self._factors(self.mi)
        self.mean = W.mean(0)
        self.spread = W.std(0).clamp_min(1e-300) if self.normalisation == "column" else None
        self.scale = (self._standardise(W) * self.factors).pow(2).mean().sqrt().clamp_min(1e-300)
        return self

    def _factors(self, mi: torch.Tensor) -> torch.Tensor:
        if self.weighting == "none":
            return torch.ones_like(mi)
        if mi.max() <= 0:
            raise ValueError(
                "R carries no information on any column of W (all mutual informations are 0, "
                "e.g. constant rewards); use weighting='none' or give varied rewards"
            )
        m = torch.maximum(mi, self.mi_floor * mi.max())
        return {"sqrt": m.sqrt, "linear": lambda: m, "square": m.square}[self.weighting]()

    def _standardise(self, W: torch.Tensor) -> torch.Tensor:
        centred = W - self.mean
        return centred if self.spread is None else centred / self.spread

    def transform(self, W: torch.Tensor) -> torch.Tensor:
        """Weights (..., D) -> weighted targets Y_MI (..., D)."""
        self._require_fit()
        return self._standardise(W) * self.factors / self.scale

    def untransform(self, Y: torch.Tensor) -> torch.Tensor:
        """Weighted targets (..., D) -> weights (..., D); dimensions with f_d = 0 at the mean."""
        self._require_fit()
        scaled = Y * self.scale
        safe = torch.where(self.factors > 0, self.factors, torch.ones_like(self.factors))
        centred = torch.where(self.factors > 0, scaled / safe, torch.zeros_like(scaled))
        return (centred if self.spread is None else centred * self.spread) + self.mean

    def state_dict(self) -> dict:
        """Settings and fitted tensors; :meth:`from_state_dict` rebuilds the same transform."""
        self._require_fit()
        return {"weighting": self.weighting, "mi_floor": self.mi_floor, "mi_options": self.mi_options,
                "relevance": self.relevance, "normalisation": self.normalisation, "spread": self.spread,
                **{k: getattr(self, k) for k in self.STATE}}

    @classmethod
    def from_state_dict(cls, state: dict) -> "MIWeighting":
        """The transform saved by :meth:`state_dict`."""
        weighting = cls(state["weighting"], state["mi_floor"], state["mi_options"],
                        state.get("relevance", "mi"), state.get("normalisation", "global"))
        for key in cls.STATE:
            setattr(weighting, key, state[key])
        weighting.spread = state.get("spread")
        return weighting

    def _require_fit(self) -> None:
        if self.mi is None:
            raise RuntimeError("MIWeighting is not fitted: call fit(W, R) first")
