"""Mutual information between each ProMP weight and the reward (paper Sec. II-D, Eq. 11).

Two estimators of I(w_d; R) from N samples, both in nats:

* ``"binned"`` (the paper's choice, its ref. [19]): both variables are cut into B bins and the
  plug-in I = H(w) + H(R) - H(w, R) is taken on the counts. ``binning="equal-frequency"``
  (default) bins by rank, so the estimate does not change under monotone transforms;
  ``"equal-width"`` cuts [min, max] of each variable into B intervals of equal width.
  Default B = max(2, floor(sqrt(N / 5))), the rule that keeps at least five expected samples per
  cell of the B x B table (B = 3 at N = 50, 20 at N = 2000).
* ``"knn"``: Kraskov-Stoegbauer-Grassberger estimator 1 (Kraskov, Stoegbauer & Grassberger 2004,
  Eq. 8) with k neighbours in the max-norm, I = psi(k) + psi(N) - < psi(n_w + 1) + psi(n_R + 1) >,
  on the columns and rewards standardised to zero mean and unit standard deviation.

The plug-in binned estimate is biased upwards by about (B - 1)^2 / (2N) nats, which at N = 50
is as large as the signal. Corrections (``correction``):

* ``"miller-madow"``: adds (m_w + m_R - m_wR - 1) / (2N) (m = occupied cells), the first-order
  bias term of each entropy (binned estimator only; the kNN estimate is returned raw).
* ``"permutation"``: subtracts the mean estimate against ``n_permutations`` shuffles of R, i.e.
  the estimator's own value under independence at this N.
* ``None``: the raw estimate.

Every result is clipped at zero (MI >= 0).

Cost (N samples, D columns, P shuffles): binned O(D N log N) for one sort per column, then
O(D N) per shuffle (one bincount; the columns of W are ranked once, only the reward's bin codes
are shuffled), memory O(D N + D B^2). kNN: one KD-tree per column and shuffle
(``scipy.spatial.cKDTree``, O(N log N), about 80 % of the time; the columns are shared out over
``torch.get_num_threads()`` threads) for the k-th neighbour distances. The marginal counts of all
columns are found at once: each column (sorted once) and each shuffle's sorted reward keep a table
of 4N equal-width buckets, which places s_i -/+ eps_i in O(1) up to the few samples of its bucket
(a variable with a bucket of more than 16 samples, e.g. heavy tails or an outlier, is bisected
instead, O(N log N)), and exact float64 comparisons settle the ends. psi(n + 1) is read from a
table. Memory O(D N).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import partial

import numpy as np
import torch
from scipy.spatial import cKDTree

from torchlatent._checks import DTYPE, as_tensor, check_choice, check_positive_int

ESTIMATORS = ("binned", "knn")
BINNINGS = ("equal-frequency", "equal-width")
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
    binning: str = "equal-frequency",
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
        seed: seed of the shuffles (``torch.randperm`` on a generator seeded with it).
        binning: ``"equal-frequency"`` or ``"equal-width"`` bins for ``estimator="binned"``.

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
    check_choice(binning, "binning", BINNINGS)
    if correction == "permutation":
        n_permutations = check_positive_int(n_permutations, "n_permutations")
    if R.max() == R.min():
        return torch.zeros(W.shape[1], dtype=DTYPE)
    if estimator == "binned":
        bins = default_bins(n) if bins is None else check_positive_int(bins, "bins", minimum=2)
        estimate = _BinnedMI(W, R, bins, miller_madow=correction == "miller-madow", binning=binning)
    else:
        k = check_positive_int(k, "k")
        if k >= n:
            raise ValueError(f"k must be smaller than the number of samples {n}, got {k}")
        estimate = _KSGMI(W, R, k)
    mi = estimate(torch.arange(n))
    if correction == "permutation":
        generator = torch.Generator().manual_seed(seed)
        shuffled = [estimate(torch.randperm(n, generator=generator)) for _ in range(n_permutations)]
        mi = mi - torch.stack(shuffled).mean(0)
    return mi.clamp_min(0.0)


def _run_starts(ordered: np.ndarray) -> np.ndarray:
    """Index of the first entry of the run of tied values holding each entry of sorted rows (..., N)."""
    n = ordered.shape[-1]
    starts = np.broadcast_to(np.arange(n), ordered.shape).copy()
    starts[..., 1:][ordered[..., 1:] == ordered[..., :-1]] = 0
    return np.maximum.accumulate(starts, axis=-1, out=starts)


def _run_ends(ordered: np.ndarray) -> np.ndarray:
    """One past the last entry of the run of tied values holding each entry of sorted rows (..., N)."""
    n = ordered.shape[-1]
    ends = np.broadcast_to(np.arange(1, n + 1), ordered.shape).copy()
    ends[..., :-1][ordered[..., 1:] == ordered[..., :-1]] = n
    return np.minimum.accumulate(ends[..., ::-1], axis=-1)[..., ::-1]


def _ranks(x: np.ndarray) -> np.ndarray:
    """Number of strictly smaller entries in its row of each entry of x (..., N); one sort per row."""
    n = x.shape[-1]
    rows = np.ascontiguousarray(x).reshape(-1, n)
    order = np.argsort(rows, axis=-1)
    order += np.arange(0, rows.size, n)[:, None]  # flat positions of the sorted entries
    ranks = np.empty(rows.size, dtype=np.int64)
    ranks[order.ravel()] = _run_starts(rows.ravel().take(order)).ravel()
    return ranks.reshape(x.shape)


def _equal_frequency_bins(x: torch.Tensor, bins: int) -> torch.Tensor:
    """Bin index in [0, bins) of each entry of x (..., N) by rank; ties share the lower rank."""
    n = x.shape[-1]
    return torch.from_numpy(_ranks(x.detach().cpu().numpy()) * bins // n)


def _equal_width_bins(x: torch.Tensor, bins: int) -> torch.Tensor:
    """Bin index in [0, bins) of each entry of x (..., N): [min, max] of each row cut into equal widths."""
    lo, hi = x.min(-1, keepdim=True).values, x.max(-1, keepdim=True).values
    scaled = (x - lo) / (hi - lo).clamp_min(1e-300)  # a constant row lands in bin 0
    return (scaled * bins).floor().clamp(0, bins - 1).to(torch.int64)


def _plogp_table(n: int) -> torch.Tensor:
    """(n + 1,) p log p at p = c / n for every count c = 0..n (0 log 0 = 0)."""
    p = torch.arange(n + 1, dtype=DTYPE) / n
    return p * torch.log(p.clamp_min(1e-300))


class _BinnedMI:
    """Plug-in binned MI (Eq. 11) of the columns of W (N, D) with shuffles of R (N,).

    W's and R's bin codes (equal-frequency or equal-width ``binning``) are computed once; calling
    with a permutation (N,) of the samples returns the (D,) estimate against R[permutation], with
    one bincount over the (D, B, B) table.
    """

    def __init__(self, W: torch.Tensor, R: torch.Tensor, bins: int, miller_madow: bool,
                 binning: str = "equal-frequency"):
        n, dim = W.shape
        self.n, self.bins, self.miller_madow = n, bins, miller_madow
        self.plogp = _plogp_table(n)
        codes = _equal_frequency_bins if binning == "equal-frequency" else _equal_width_bins
        w_codes = codes(W.T.contiguous(), bins)  # (D, N)
        r_codes = codes(R, bins)  # (N,)
        index_dtype = torch.int32 if dim * bins * bins < 2**31 else torch.int64
        w_codes, r_codes = w_codes.to(index_dtype), r_codes.to(index_dtype)
        rows = torch.arange(dim, dtype=index_dtype)[:, None] * bins  # (D, 1) row offsets
        self.h_w, self.m_w = self._entropy(_counts(w_codes + rows, dim, bins))
        h_r, m_r = self._entropy(_counts(r_codes[None], 1, bins))
        self.h_r, self.m_r = h_r.expand(dim), (m_r.expand(dim) if miller_madow else None)
        # joint cell of each sample in the flattened (D, B, B) table, less R's code
        self.joint_base = (w_codes + rows) * bins
        self.r_codes = r_codes
        self._joint_labels = torch.empty_like(self.joint_base)
        self.dim = dim

    def _entropy(self, counts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Plug-in entropy (nats) of each row of integer counts (D, K), and its occupied cells (Miller-Madow)."""
        entropy = -self.plogp.index_select(0, counts.reshape(-1)).view(counts.shape).sum(-1)
        return entropy, ((counts > 0).sum(-1).to(DTYPE) if self.miller_madow else None)

    def __call__(self, permutation: torch.Tensor) -> torch.Tensor:
        torch.add(self.joint_base, self.r_codes[permutation], out=self._joint_labels)
        h_wr, m_wr = self._entropy(_counts(self._joint_labels, self.dim, self.bins**2))
        mi = self.h_w + self.h_r - h_wr
        if self.miller_madow:
            mi = mi + (self.m_w + self.m_r - m_wr - 1) / (2 * self.n)
        return mi


def _counts(flat_labels: torch.Tensor, rows: int, n_labels: int) -> torch.Tensor:
    """(rows, n_labels) histogram of labels (rows, N) already offset by row * n_labels."""
    return torch.bincount(flat_labels.reshape(-1), minlength=rows * n_labels).view(rows, n_labels)


class _KSGMI:
    """KSG estimator 1 (Kraskov et al. 2004, Eq. 8) of the columns of W (N, D) with shuffles of R (N,).

    For each sample i, eps_i is the max-norm distance to its k-th neighbour in the joint space
    (w_d, r) (one KD-tree per column), and n_w, n_R count the other samples strictly closer than
    eps_i in each marginal (``_Marginals.count_closer``, all columns at once). psi(n + 1) is read
    from a table of psi(1..N).
    """

    def __init__(self, W: torch.Tensor, R: torch.Tensor, k: int):
        self.n, self.k, self.R = W.shape[0], k, R
        w = (W - W.mean(0)) / W.std(0).clamp_min(1e-300)
        _check_standardised(w, "W")
        self.w = w.T.contiguous().detach().cpu().numpy()  # (D, N)
        self.w_order = np.argsort(self.w, axis=-1)
        self.w_marginals = _Marginals(np.take_along_axis(self.w, self.w_order, axis=-1))
        self.psi = torch.special.digamma(torch.arange(1, self.n + 1, dtype=DTYPE))  # psi(n + 1), n = 0..N-1
        self.constant = (torch.special.digamma(torch.tensor(float(k), dtype=DTYPE))
                         + torch.special.digamma(torch.tensor(float(self.n), dtype=DTYPE)))

    def __call__(self, permutation: torch.Tensor) -> torch.Tensor:
        R = self.R[permutation]
        r = _check_standardised((R - R.mean()) / R.std(), "R").detach().cpu().numpy()
        r_order = np.argsort(r)
        eps = self._knn_distances(r)  # (D, N)
        itself = eps > 0  # each sample is strictly within eps of itself unless eps = 0
        n_w = self._in_sample_order(self.w_marginals.count_closer(np.take_along_axis(eps, self.w_order, -1)),
                                    self.w_order) - itself
        n_r = _Marginals(r[r_order][None]).count_closer(eps[:, r_order])
        n_r = self._in_sample_order(n_r, np.broadcast_to(r_order, n_r.shape)) - itself
        psi = self.psi[torch.from_numpy(n_w)] + self.psi[torch.from_numpy(n_r)]
        return self.constant - psi.mean(-1)

    def _knn_distances(self, r: np.ndarray) -> np.ndarray:
        """(D, N) max-norm distance of each sample to its k-th neighbour in (w_d, r), one KD-tree per column.

        The columns are shared out over ``torch.get_num_threads()`` threads (cKDTree releases the GIL).
        """
        column = partial(_knn_distance, r=r, k=self.k)
        threads = min(torch.get_num_threads(), len(self.w))
        if threads < 2:
            return np.stack([column(w) for w in self.w])
        with ThreadPoolExecutor(threads) as pool:
            return np.stack(list(pool.map(column, self.w)))

    @staticmethod
    def _in_sample_order(counts: np.ndarray, order: np.ndarray) -> np.ndarray:
        """Counts (D, N) given in the sorted orders (D, N) of each row, put back in sample order."""
        out = np.empty_like(counts)
        np.put_along_axis(out, order, counts, axis=-1)
        return out


def _check_standardised(values: torch.Tensor, name: str) -> torch.Tensor:
    """``values``, standardised ``name``, unless float64 overflowed on the way (a ValueError naming it)."""
    if not torch.isfinite(values).all():
        raise ValueError(f"{name}: standardising it overflows float64 (values too large); rescale {name}")
    return values


def _knn_distance(w: np.ndarray, r: np.ndarray, k: int) -> np.ndarray:
    """(N,) max-norm distance of each point (w_i, r_i) to its k-th nearest other point (one KD-tree)."""
    points = np.stack([w, r], axis=1)
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    eps = np.empty(len(w))
    # the (k + 1)-th nearest sample is the k-th neighbour: the sample itself is at distance 0
    eps[tree.indices] = tree.query(points[tree.indices], k=[k + 1], p=np.inf)[0][:, 0]
    return eps


class _Marginals:
    """Sorted rows s (M, N) of one variable each, for counting neighbours within a radius of each entry.

    A table of T = 4N equal-width buckets per row holds the index of the first entry at or above each
    bucket's lower edge, so a value's position in its row is read off in O(1) up to the few entries
    of its bucket; rows with a bucket of more than ``CROWDED`` entries (heavy tails, outliers) are
    searched by bisection instead. The exact position is then settled by comparisons.
    """

    CROWDED = 16

    def __init__(self, ordered: np.ndarray):
        m, n = ordered.shape
        self.n, self.s = n, ordered.ravel()
        offsets = np.arange(0, m * n, n)[:, None]
        self.starts = (_run_starts(ordered) + offsets).ravel()
        self.ends = (_run_ends(ordered) + offsets).ravel()
        self.buckets = 4 * n
        self.low = ordered[:, :1]
        span = ordered[:, -1:] - self.low  # finite: the values are standardised and checked finite
        self.scale = self.buckets / np.where(span > 0, span, np.inf)  # (M, 1); 0 for a constant row
        edges = self.low + np.arange(self.buckets + 1) * (span / self.buckets)
        table = np.stack([np.searchsorted(row, e) for row, e in zip(ordered, edges)])  # (M, T + 1)
        self.crowded = np.diff(table, axis=-1).max(-1) > self.CROWDED  # (M,)
        self.table = (table + offsets).ravel()
        self.table_rows = np.arange(0, m * (self.buckets + 1), self.buckets + 1)[:, None]  # (M, 1)
        self.ordered = ordered

    def count_closer(self, eps: np.ndarray) -> np.ndarray:
        """(D, N) number of j with |s_i - s_j| < eps_i in the row of each i (eps (D, N) in sorted order).

        M = D rows are paired with the D rows of eps, M = 1 row with all of them. The difference is
        the float64 one, s_i - s_j, which is non-increasing in s_j: the j with s_i - s_j < eps_i and
        s_i - s_j > -eps_i form a range [lo, hi) of the sorted row. Each end starts from the bucket
        table's guess for s_i -/+ eps_i and is moved run by run of tied values until the exact
        predicate changes there.
        """
        d, n = eps.shape
        paired = self.s.size > n
        rows = slice(None) if paired else np.zeros(d, dtype=np.int64)
        s = self.s.reshape(-1, n)[rows]  # (D, N) own value of each query
        first = np.repeat(np.arange(d) * n if paired else np.zeros(d, dtype=np.int64), n)  # its row's flat start
        lo, hi = self._guess(s - eps, rows), self._guess(s + eps, rows)
        s, eps = s.ravel(), eps.ravel()
        lo = self._settle(lo, first, lambda i, value: s[i] - value >= eps[i])
        hi = self._settle(hi, first, lambda i, value: s[i] - value > -eps[i])
        return np.maximum(hi - lo, 0).reshape(d, n)

    def _guess(self, values: np.ndarray, rows) -> np.ndarray:
        """Flat index (D * N,) of the first entry at or above the lower edge of each value's (D, N) bucket
        (at or above the value itself in crowded rows)."""
        bucket = np.clip((values - self.low[rows]) * self.scale[rows], 0, self.buckets).astype(np.int64)
        guess = self.table[bucket + self.table_rows[rows]]
        row_of = np.arange(len(self.ordered))[rows]
        for d in np.flatnonzero(self.crowded[rows]):
            guess[d] = np.searchsorted(self.ordered[row_of[d]], values[d]) + row_of[d] * self.n
        return guess.ravel()

    def _settle(self, j: np.ndarray, first: np.ndarray, before) -> np.ndarray:
        """Move each flat guess j_i to the first index of its row [first_i, first_i + N] whose value fails
        ``before(i, value)``, a predicate that is true then false along the sorted values."""
        s, last, every = self.s, first + self.n, slice(None)
        rows = np.flatnonzero((j > first) & ~before(every, s[np.maximum(j - 1, first)]))
        while rows.size:  # the entry left of j already fails: move left by one run
            j[rows] = self.starts[j[rows] - 1]
            rows = rows[j[rows] > first[rows]]
            rows = rows[~before(rows, s[j[rows] - 1])]
        rows = np.flatnonzero((j < last) & before(every, s[np.minimum(j, last - 1)]))
        while rows.size:  # the entry at j still holds: move right by one run
            j[rows] = self.ends[j[rows]]
            rows = rows[j[rows] < last[rows]]
            rows = rows[before(rows, s[j[rows]])]
        return j
