"""Mutual information between each ProMP weight and the reward (paper Sec. II-D, Eq. 11).

Two estimators of I(w_d; R) from N samples, both in nats:

* ``"binned"`` (the paper's choice, its ref. [19]): both variables are cut into B equal-frequency
  bins (by rank, so the estimate does not change under monotone transforms) and the plug-in
  I = H(w) + H(R) - H(w, R) is taken on the counts. Default B = max(2, floor(sqrt(N / 5))),
  the rule that keeps at least five expected samples per cell of the B x B table
  (B = 3 at N = 50, 20 at N = 2000).
* ``"knn"``: Kraskov-Stoegbauer-Grassberger estimator 1 with k neighbours in the max-norm,
  I = psi(k) + psi(N) - < psi(n_w + 1) + psi(n_R + 1) >.

The plug-in binned estimate is biased upwards by about (B - 1)^2 / (2N) nats, which at N = 50
is as large as the signal. Corrections (``correction``):

* ``"miller-madow"``: adds (m_w + m_R - m_wR - 1) / (2N) (m = occupied cells), the first-order
  bias term of each entropy.
* ``"permutation"``: subtracts the mean estimate against ``n_permutations`` shuffles of R, i.e.
  the estimator's own value under independence at this N.
* ``None``: the raw estimate.

Every result is clipped at zero (MI >= 0).
"""

from __future__ import annotations

import torch

from ._checks import DTYPE, as_tensor, check_choice, check_positive_int

ESTIMATORS = ("binned", "knn")
CORRECTIONS = ("miller-madow", "permutation", None)


def default_bins(n_samples: int) -> int:
    """B = max(2, floor(sqrt(N / 5))) equal-frequency bins per variable."""
    return max(2, int((n_samples / 5) ** 0.5))


def mutual_information(
    W,
    R,
    bins: int | None = None,
    estimator: str = "binned",
    correction: str | None = "permutation",
    k: int = 3,
    n_permutations: int = 50,
    seed: int = 0,
) -> torch.Tensor:
    """MI of each column of ``W`` with ``R``.

    Args:
        W: (N, D) samples, e.g. ProMP weights of N demonstrations.
        R: (N,) rewards.
        bins: bins per variable for ``estimator="binned"``; default ``default_bins(N)``.
        estimator: ``"binned"`` or ``"knn"``.
        correction: ``"permutation"``, ``"miller-madow"`` or ``None`` (see module docstring).
        k: neighbours for ``estimator="knn"``.
        n_permutations: shuffles for ``correction="permutation"``.
        seed: seed of the shuffles.

    Returns:
        (D,) MI estimates in nats, each >= 0.

    Example:
        >>> M = mutual_information(W, R)            # binned, permutation-corrected
        >>> M_knn = mutual_information(W, R, estimator="knn")
    """
    W = as_tensor(W, "W", ndim=2)
    R = as_tensor(R, "R", ndim=1)
    if R.shape[0] != W.shape[0]:
        raise ValueError(f"R has {R.shape[0]} entries but W has {W.shape[0]} rows")
    n = W.shape[0]
    if n < 4:
        raise ValueError(f"W needs at least 4 samples to estimate MI, got {n}")
    check_choice(estimator, "estimator", ESTIMATORS)
    check_choice(correction, "correction", CORRECTIONS)
    if R.max() == R.min():
        return torch.zeros(W.shape[1], dtype=DTYPE)
    if estimator == "binned":
        bins = default_bins(n) if bins is None else check_positive_int(bins, "bins", minimum=2)
        estimate = lambda rewards: _binned_mi(W, rewards, bins, miller_madow=correction == "miller-madow")
    else:
        k = check_positive_int(k, "k")
        if k >= n:
            raise ValueError(f"k must be smaller than the number of samples {n}, got {k}")
        estimate = lambda rewards: _ksg_mi(W, rewards, k)
    mi = estimate(R)
    if correction == "permutation":
        generator = torch.Generator().manual_seed(seed)
        shuffled = [estimate(R[torch.randperm(n, generator=generator)]) for _ in range(n_permutations)]
        mi = mi - torch.stack(shuffled).mean(0)
    return mi.clamp_min(0.0)


def _equal_frequency_bins(x: torch.Tensor, bins: int) -> torch.Tensor:
    """Bin index in [0, bins) of each entry of x (..., N) by rank; ties share the lower rank."""
    n = x.shape[-1]
    ranks = (x.unsqueeze(-1) > x.unsqueeze(-2)).sum(-1)  # number of strictly smaller entries
    return torch.div(ranks * bins, n, rounding_mode="floor")


def _entropy_from_labels(labels: torch.Tensor, n_labels: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Plug-in entropy (nats) and occupied-cell count of integer labels (D, N)."""
    counts = torch.zeros(labels.shape[0], n_labels, dtype=DTYPE).scatter_add_(
        1, labels, torch.ones_like(labels, dtype=DTYPE)
    )
    p = counts / labels.shape[1]
    entropy = -(p * torch.log(p.clamp_min(1e-300))).sum(-1)
    return entropy, (counts > 0).sum(-1).to(DTYPE)


def _binned_mi(W: torch.Tensor, R: torch.Tensor, bins: int, miller_madow: bool) -> torch.Tensor:
    n = W.shape[0]
    w_bins = _equal_frequency_bins(W.T, bins)  # (D, N)
    r_bins = _equal_frequency_bins(R, bins).expand_as(w_bins)
    h_w, m_w = _entropy_from_labels(w_bins, bins)
    h_r, m_r = _entropy_from_labels(r_bins, bins)
    h_wr, m_wr = _entropy_from_labels(w_bins * bins + r_bins, bins * bins)
    mi = h_w + h_r - h_wr
    if miller_madow:
        mi = mi + (m_w + m_r - m_wr - 1) / (2 * n)
    return mi


def _ksg_mi(W: torch.Tensor, R: torch.Tensor, k: int) -> torch.Tensor:
    n = W.shape[0]
    w = (W - W.mean(0)) / W.std(0).clamp_min(1e-300)
    r = (R - R.mean()) / R.std()
    d_w = (w.T.unsqueeze(-1) - w.T.unsqueeze(-2)).abs()  # (D, N, N)
    d_r = (r.unsqueeze(-1) - r.unsqueeze(-2)).abs().expand_as(d_w)
    d_joint = torch.maximum(d_w, d_r)
    eye = torch.eye(n, dtype=torch.bool)
    d_joint = d_joint.masked_fill(eye, float("inf"))
    eps = d_joint.kthvalue(k, dim=-1).values.unsqueeze(-1)  # distance to k-th neighbour
    n_w = ((d_w < eps) & ~eye).sum(-1).to(DTYPE)
    n_r = ((d_r < eps) & ~eye).sum(-1).to(DTYPE)
    digamma = torch.special.digamma
    k_t = torch.tensor(float(k), dtype=DTYPE)
    n_t = torch.tensor(float(n), dtype=DTYPE)
    return digamma(k_t) + digamma(n_t) - (digamma(n_w + 1) + digamma(n_r + 1)).mean(-1)
