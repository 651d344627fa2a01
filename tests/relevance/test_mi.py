import math

import numpy as np
import pytest
import torch

from torchlatent import ProMP, mutual_information
from torchlatent.relevance.mi import _KSGMI, _BinnedMI, default_bins
from torchlatent.tasks.feeding import DEFAULT_DEMOS


def gaussian_pair(rho, n, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, generator=g, dtype=torch.float64)
    y = rho * x + math.sqrt(1 - rho**2) * torch.randn(n, generator=g, dtype=torch.float64)
    return x[:, None], y


@pytest.mark.parametrize("rho", [0.3, 0.6, 0.8])
@pytest.mark.parametrize(
    "options",
    [
        {"estimator": "binned", "correction": "miller-madow"},
        {"estimator": "binned", "correction": "permutation", "n_permutations": 10},
        {"estimator": "knn", "correction": None},
    ],
)
def test_matches_gaussian_closed_form(rho, options):
    x, y = gaussian_pair(rho, 2000, seed=int(10 * rho))
    truth = -0.5 * math.log(1 - rho**2)
    assert abs(mutual_information(x, y, **options).item() - truth) < 0.05


@pytest.mark.parametrize("estimator", ["binned", "knn"])
def test_near_zero_for_independent_data(estimator):
    g = torch.Generator().manual_seed(5)
    W = torch.randn(2000, 3, generator=g, dtype=torch.float64)
    R = torch.randn(2000, generator=g, dtype=torch.float64)
    mi = mutual_information(W, R, estimator=estimator, correction="permutation", n_permutations=5)
    assert (mi >= 0).all() and mi.max() < 0.01


def test_plain_binned_is_biased_at_small_n_and_corrections_remove_it():
    g = torch.Generator().manual_seed(6)
    W = torch.randn(50, 33, generator=g, dtype=torch.float64)
    R = torch.randn(50, generator=g, dtype=torch.float64)
    raw = mutual_information(W, R, correction=None, bins=7)
    assert raw.mean() > 0.2  # about (bins - 1)^2 / (2N) = 0.36 nats of pure bias
    corrected = mutual_information(W, R, correction="permutation", bins=7)
    assert corrected.mean() < 0.05


def test_invariant_to_monotone_transform():
    x, y = gaussian_pair(0.6, 500, seed=1)
    a = mutual_information(x, y, correction=None)
    b = mutual_information(torch.exp(3 * x), y**3, correction=None)
    assert torch.allclose(a, b)


def test_constant_reward_gives_zero():
    W = torch.randn(20, 4, dtype=torch.float64)
    assert (mutual_information(W, torch.ones(20)) == 0).all()


def test_default_bins_rule():
    assert default_bins(50) == 3 and default_bins(2000) == 20 and default_bins(4) == 2


def test_same_seed_same_result():
    x, y = gaussian_pair(0.5, 100, seed=2)
    assert torch.equal(mutual_information(x, y, seed=3), mutual_information(x, y, seed=3))


@pytest.mark.parametrize(
    "W, R, kwargs, match",
    [
        (torch.zeros(10), torch.zeros(10), {}, "W must have rank 2"),
        (torch.zeros(10, 2), torch.zeros(9), {}, "R has 9"),
        (torch.zeros(10, 2), torch.tensor([float("inf")] * 10), {}, "R contains NaN or inf"),
        (torch.zeros(10, 2), torch.arange(10.0), {"estimator": "kde"}, "estimator"),
        (torch.zeros(10, 2), torch.arange(10.0), {"correction": "x"}, "correction"),
        (torch.zeros(10, 2), torch.arange(10.0), {"bins": 1}, "bins must be >= 2, got 1"),
        (torch.zeros(3, 2), torch.arange(3.0), {}, "W needs at least 4 samples to estimate MI, got 3"),
        (torch.zeros(10, 2), torch.arange(10.0), {"estimator": "knn", "k": 0}, "k must be >= 1, got 0"),
        (torch.zeros(10, 2), torch.arange(10.0), {"estimator": "knn", "k": 10},
         "k must be smaller than the number of samples 10, got 10"),
        (torch.zeros(10, 2), torch.arange(10.0), {"bins": 2.5}, "bins must be an integer >= 2, got 2.5"),
        (torch.zeros(10, 2), torch.arange(10.0), {"n_permutations": 0}, "n_permutations must be >= 1, got 0"),
    ],
)
def test_bad_input(W, R, kwargs, match):
    with pytest.raises(ValueError, match=match):
        mutual_information(W, R, **kwargs)


def gauss_inputs(n, rhos, seed):
    """W (n, len(rhos)) with column correlations rhos to z, R = z^3 + noise."""
    g = torch.Generator().manual_seed(seed)
    z = torch.randn(n, generator=g, dtype=torch.float64)
    cols = [rho * z + math.sqrt(1 - rho**2) * torch.randn(n, generator=g, dtype=torch.float64) for rho in rhos]
    return torch.stack(cols, 1), z**3 + 0.1 * torch.randn(n, generator=g, dtype=torch.float64)


def tied_inputs():
    """Integer-valued W (120, 3) with a constant column, R with ties."""
    g = torch.Generator().manual_seed(12)
    W = torch.round(2 * torch.randn(120, 3, generator=g, dtype=torch.float64))
    W[:, 2] = 1.5
    return W, torch.round(W[:, 0] + torch.randn(120, generator=g, dtype=torch.float64))


def feeding_inputs():
    """ProMP weights (50, 33) of the shipped feeding demonstrations and their Eq. 18 rewards."""
    data = np.load(DEFAULT_DEMOS["wam"])
    demos = torch.as_tensor(data["demos"], dtype=torch.float64)
    bowl = torch.as_tensor(data["bowl"], dtype=torch.float64)
    lowest = demos[torch.arange(len(demos)), demos[..., 2].argmin(1)]  # (N, 3) lowest point of each demo
    return ProMP(n_basis=11).fit(demos), -torch.linalg.vector_norm(lowest - bowl, dim=-1) ** 2


INPUTS = {"gauss": lambda: gauss_inputs(200, [0.0, 0.4, 0.7, 0.9], 11), "ties": tied_inputs,
          "feeding": feeding_inputs, "gauss1000": lambda: gauss_inputs(1000, [0.3, 0.8], 13)}
OPTIONS = {
    "binned-none": dict(correction=None),
    "binned-mm": dict(correction="miller-madow"),
    "binned-perm": dict(),
    "binned-b5-perm-s3": dict(bins=5, seed=3, n_permutations=20),
    "knn-none": dict(estimator="knn", correction=None),
    "knn-k5-none": dict(estimator="knn", k=5, correction=None),
    "knn-perm": dict(estimator="knn", n_permutations=10, seed=1),
}
PINNED = {  # values of the dense (D, N, N) implementation of torchlatent 0.1.0, kept to 1e-12
    ('gauss', 'binned-none'): [0.07406202678224139, 0.10472594075476627, 0.33427294963773635, 0.6352441950247307],
    ('gauss', 'binned-mm'): [0.011562026782241386, 0.04222594075476627, 0.27927294963773636, 0.6002441950247307],
    ('gauss', 'binned-perm'): [0.005863872870050621, 0.03852741998477377, 0.26846993476499154, 0.5688788028146696],
    ('gauss', 'binned-b5-perm-s3'): [0.0, 0.04041934577355706, 0.23343484715509683, 0.588113107780165],
    ('gauss', 'knn-none'): [0.0, 0.0, 0.31035944354673894, 0.7824310515819386],
    ('gauss', 'knn-k5-none'): [0.0, 0.003718135367513753, 0.24246706101982163, 0.6871201385575096],
    ('gauss', 'knn-perm'): [0.0, 0.0, 0.32812721432129754, 0.7806415168424231],
    ('ties', 'binned-none'): [0.6324712312535787, 0.019608748972431478, 0.0],
    ('ties', 'binned-mm'): [0.6116378979202454, 0.0, 0.0],
    ('ties', 'binned-perm'): [0.5919505696752578, 0.0, 0.0],
    ('ties', 'binned-b5-perm-s3'): [0.6583856445252166, 0.04544715304222462, 0.0],
    ('ties', 'knn-none'): [5.55654874696537, 3.101855944753744, 6.595512664269226],
    ('ties', 'knn-k5-none'): [4.622729828384408, 1.3085812253985196, 6.939050388024112],
    ('ties', 'knn-perm'): [3.079290656306382, 0.6033681536105044, 8.881784197001252e-16],
    ('feeding', 'binned-none'): [
        0.03662435992976798, 0.03949130117042099, 0.054427325612008914, 0.09243423568122644, 0.10115666786901567,
        0.07651970131535046, 0.1594161376984502, 0.10518377057915318, 0.11783751148137966, 0.061803367818567434,
        0.0681173310346157, 0.060779328227665186, 0.046867343376979065, 0.1502975648043905, 0.09776968897298666,
        0.12553361559499265, 0.10621009865332987, 0.09552315634995878, 0.08054680402548842, 0.12118645097780067,
        0.1079526293408315, 0.0660927778396676, 0.013951903491684625, 0.010602963995263615, 0.03040847919269485,
        0.17806149142639605, 0.02822198964903322, 0.010602963995264059, 0.017979006201822134, 0.14775217673071328,
        0.15883605696370795, 0.06467030905922, 0.0525989373750102,
    ],
    ('feeding', 'binned-mm'): [
        0.0, 0.0, 0.014427325612008914, 0.05243423568122644, 0.06115666786901567, 0.03651970131535046,
        0.11941613769845019, 0.06518377057915317, 0.07783751148137966, 0.021803367818567433, 0.0281173310346157,
        0.020779328227665185, 0.006867343376979064, 0.11029756480439049, 0.057769688972986656, 0.08553361559499265,
        0.06621009865332986, 0.05552315634995878, 0.040546804025488416, 0.08118645097780067, 0.06795262934083149,
        0.026092777839667604, 0.0, 0.0, 0.0, 0.13806149142639604, 0.0, 0.0, 0.0, 0.10775217673071327,
        0.11883605696370794, 0.02467030905922, 0.012598937375010201,
    ],
    ('feeding', 'binned-perm'): [
        0.0, 0.0, 0.016448551112990907, 0.04829674046361986, 0.05597080625363152, 0.04083426272832211,
        0.11760973045375, 0.05759696211409353, 0.07187566603636032, 0.022203446502374824, 0.02508099426144516,
        0.020055604670440264, 0.0025799218172046848, 0.11299408072486555, 0.060694723809857874, 0.0874593361869862,
        0.06412079951339894, 0.05688487219164755, 0.03850672470029595, 0.07992452520317228, 0.06166825234885711,
        0.027004283279568983, 0.0, 0.0, 0.0, 0.1409824832372748, 0.0, 0.0, 0.0, 0.10306836962805384,
        0.12250921875981541, 0.018800212979168632, 0.013341634621304735,
    ],
    ('feeding', 'knn-none'): [
        0.0, 0.0, 0.05067859398957264, 0.11111037169292448, 0.09241801313106812, 0.1694034239998663,
        0.14393294885945718, 0.07683342918583946, 0.07072285962620661, 0.0, 0.0, 0.011786263136856157,
        0.00726652422872931, 0.09995192955994536, 0.0, 0.14313485047539398, 0.1643913552471421, 0.04843664631658129,
        0.0, 0.17096344025601073, 0.08580925470708767, 0.13009024728535934, 0.0, 0.0, 0.07469241674904215,
        0.10163301244897127, 0.18695783184573767, 0.0, 0.13008631398487047, 0.1002467139053218, 0.0,
        0.0936797989303697, 0.06738657862136677,
    ],
    ('feeding', 'knn-perm'): [
        0.008054143510078583, 0.0, 0.06160300788569924, 0.1375529495138422, 0.10475236558983773, 0.2065171564669977,
        0.17082094900361272, 0.07356108355232224, 0.12299012111999756, 0.0, 0.0, 0.07094887774164631,
        0.018556049467209144, 0.08516935798783339, 0.0, 0.18407907070517285, 0.14083109283385378, 0.0282973175912284,
        0.0, 0.1678237284119076, 0.13816831479931863, 0.1578991603585674, 0.0, 0.0, 0.12488352550283555,
        0.09377534841076196, 0.18334783343607333, 0.0, 0.13396186067880045, 0.062180769462603626, 0.0,
        0.11890206914057214, 0.08080353114935405,
    ],
    ('gauss1000', 'binned-perm'): [0.04287290084733582, 0.4228360801102312],
    ('gauss1000', 'knn-none'): [0.002636864304302655, 0.47287392300469033],
}


@pytest.mark.parametrize("case", list(PINNED))
def test_values_are_pinned(case):
    inputs, options = case
    W, R = INPUTS[inputs]()
    expected = torch.tensor(PINNED[case], dtype=torch.float64)
    assert torch.allclose(mutual_information(W, R, **OPTIONS[options]), expected, rtol=0, atol=1e-12)


def dense_reference(W, R, estimator, k=3, bins=None):
    """The estimators' definitions on dense (D, N, N) comparisons (uncorrected), for small N."""
    n = W.shape[0]
    if estimator == "binned":
        bins = bins or default_bins(n)
        code = lambda x: (x.unsqueeze(-1) > x.unsqueeze(-2)).sum(-1) * bins // n  # rank: strictly smaller
        w, r = code(W.T), code(R).expand(W.shape[1], n)
        counts = lambda labels, m: torch.bincount(labels, minlength=m).tolist()
        entropy = lambda labels, m: -sum(c / n * math.log(c / n) for c in counts(labels, m) if c)
        return torch.tensor([entropy(a, bins) + entropy(b, bins) - entropy(a * bins + b, bins * bins)
                             for a, b in zip(w, r)], dtype=torch.float64)
    w = ((W - W.mean(0)) / W.std(0).clamp_min(1e-300)).T
    r = (R - R.mean()) / R.std()
    d_w = (w.unsqueeze(-1) - w.unsqueeze(-2)).abs()
    d_r = (r.unsqueeze(-1) - r.unsqueeze(-2)).abs().expand_as(d_w)
    eye = torch.eye(n, dtype=torch.bool)
    eps = torch.maximum(d_w, d_r).masked_fill(eye, math.inf).kthvalue(k, dim=-1).values.unsqueeze(-1)
    n_w, n_r = [((d < eps) & ~eye).sum(-1).double() for d in (d_w, d_r)]
    psi = torch.special.digamma
    scalar = lambda v: torch.tensor(float(v), dtype=torch.float64)
    return psi(scalar(k)) + psi(scalar(n)) - (psi(n_w + 1) + psi(n_r + 1)).mean(-1)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("estimator", ["binned", "knn"])
def test_matches_dense_definition_with_ties(seed, estimator):
    g = torch.Generator().manual_seed(seed)
    n = 30 + 7 * seed
    W = torch.randint(-2, 3, (n, 3), generator=g).double() * 0.1  # few distinct values, tied distances
    W[:, 1] += 1e-3 * torch.randint(0, 2, (n,), generator=g)
    R = torch.randint(0, 4, (n,), generator=g).double() * 0.1 + W[:, 0]
    k = 1 + seed % 4
    got = mutual_information(W, R, estimator=estimator, correction=None, k=k, bins=2 + seed)
    assert torch.allclose(got, dense_reference(W, R, estimator, k=k, bins=2 + seed).clamp_min(0), rtol=0, atol=1e-12)


@pytest.mark.parametrize("options", [{}, {"correction": "miller-madow"},
                                     {"estimator": "knn", "correction": None},
                                     {"estimator": "knn", "n_permutations": 2}])
def test_large_n_runs_in_linear_memory(options):
    # a (D, N, N) comparison at N = 5000 would take 1 GB per tensor
    x, y = gaussian_pair(0.6, 5000, seed=4)
    W = torch.cat([x, torch.randn(5000, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64)], 1)
    mi = mutual_information(W, y, **options)
    assert mi.shape == (5,) and abs(mi[0].item() + 0.5 * math.log(1 - 0.36)) < 0.05 and mi[1:].max() < 0.02


def test_permutation_correction_is_the_mean_over_seeded_shuffles():
    x, y = gaussian_pair(0.5, 300, seed=7)
    W = torch.cat([x, x**2], 1)
    for estimator, estimate in [("binned", _BinnedMI(W, y, default_bins(300), miller_madow=False)),
                                ("knn", _KSGMI(W, y, k=3))]:
        g = torch.Generator().manual_seed(4)  # shuffles: torch.randperm(N) on a generator seeded with `seed`
        shuffled = torch.stack([estimate(torch.randperm(300, generator=g)) for _ in range(5)])
        expected = (estimate(torch.arange(300)) - shuffled.mean(0)).clamp_min(0)
        got = mutual_information(W, y, estimator=estimator, n_permutations=5, seed=4)
        assert expected[0] > 0.05 and torch.allclose(got, expected, rtol=0, atol=1e-12)


def discretised_gaussian_mi(rho, x_edges, y_edges):
    """MI (nats) of a standard bivariate Gaussian with correlation rho cut at the given edges."""
    from scipy.stats import multivariate_normal

    gauss = multivariate_normal(mean=[0.0, 0.0], cov=[[1.0, rho], [rho, 1.0]])
    cdf = np.array([[gauss.cdf([a, b]) for b in y_edges] for a in x_edges])  # edges with +-8 as the tails
    p = np.diff(np.diff(cdf, axis=0), axis=1)
    px, py = p.sum(1, keepdims=True), p.sum(0, keepdims=True)
    p, outer = p.ravel(), (px * py).ravel()
    return float(sum(pi * math.log(pi / qi) for pi, qi in zip(p, outer) if pi > 0))


@pytest.mark.parametrize("rho", [0.5, 0.8])
@pytest.mark.parametrize("bins", range(2, 9))
@pytest.mark.parametrize("binning", ["equal-frequency", "equal-width"])
def test_binned_matches_discretised_gaussian(rho, bins, binning):
    # the binned estimate converges to the MI of the discretised Gaussian (-0.5 log(1 - rho^2) as bins grow)
    from scipy.stats import norm

    x, y = gaussian_pair(rho, 20000, seed=bins)
    if binning == "equal-frequency":
        edges = [norm.ppf(np.linspace(0, 1, bins + 1))] * 2
    else:
        edges = [np.linspace(v.min().item(), v.max().item(), bins + 1) for v in (x[:, 0], y)]
    edges = [np.clip(e, -8, 8) for e in edges]
    truth = discretised_gaussian_mi(rho, *edges)
    got = mutual_information(x, y, bins=bins, binning=binning, correction="miller-madow").item()
    assert abs(got - truth) < 0.01
    assert truth <= -0.5 * math.log(1 - rho**2)


@pytest.mark.parametrize("rho", [0.3, 0.6, 0.8])
@pytest.mark.parametrize("k", range(3, 11))
@pytest.mark.parametrize("correction", [None, "permutation"])
def test_knn_matches_gaussian_closed_form_for_every_k(rho, k, correction):
    x, y = gaussian_pair(rho, 5000, seed=k)
    truth = -0.5 * math.log(1 - rho**2)
    got = mutual_information(x, y, estimator="knn", k=k, correction=correction, n_permutations=5).item()
    assert abs(got - truth) < 0.04


def test_equal_width_bins_follow_the_range():
    x = torch.tensor([[0.0], [0.1], [0.2], [10.0]], dtype=torch.float64).repeat(5, 1)
    y = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64).repeat(5)
    # width bins put the three small values together: x determines y exactly, I = H(y)
    h = -(0.75 * math.log(0.75) + 0.25 * math.log(0.25))
    got = mutual_information(x, y, bins=2, binning="equal-width", correction=None).item()
    assert abs(got - h) < 1e-12


def test_bad_binning():
    with pytest.raises(ValueError, match="binning must be one of"):
        mutual_information(torch.zeros(10, 2), torch.arange(10.0), binning="quantile")


@pytest.mark.parametrize("k", [1, 3, 5])
@pytest.mark.parametrize("threads", [1, 2])
def test_knn_matches_dense_max_norm_reference(k, threads):
    # eps_i, n_w and n_R of every sample against the dense (N, N) max-norm definition, shuffles included
    g = torch.Generator().manual_seed(20 + k)
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        for n in range(max(4, k + 1), 61, 3):
            W = torch.randint(-3, 4, (n, 4), generator=g).double() * 0.25  # few distinct values: many ties
            W[:, 1] = torch.randn(n, generator=g, dtype=torch.float64)
            W[:, 2] += 1e-9 * torch.randint(0, 2, (n,), generator=g)  # near-ties
            W[:, 3] = 2.0 if n % 2 else W[:, 3] + torch.randn(n, generator=g, dtype=torch.float64)
            W[-1, 3] = 2.0 if n % 2 else 1e6  # a constant column, or an outlier (bisection instead of buckets)
            R = torch.randint(0, 4, (n,), generator=g).double() * 0.25 + W[:, 0]
            R[0] = 3.0 if n % 3 else -1e5  # never constant
            estimate = _KSGMI(W, R, k)
            for permutation in [torch.arange(n), torch.randperm(n, generator=g), torch.randperm(n, generator=g)]:
                expected = dense_reference(W, R[permutation], "knn", k=k)
                assert torch.allclose(estimate(permutation), expected, rtol=0, atol=1e-12), (n, permutation)
    finally:
        torch.set_num_threads(previous)


def test_knn_refuses_columns_whose_standardisation_overflows():
    W = torch.tensor([[1e308, 0.0], [-1e308, 1.0], [1e308, 2.0], [-1e308, 3.0], [0.0, 4.0], [5.0, 5.0]],
                     dtype=torch.float64)
    R = torch.arange(6.0, dtype=torch.float64)
    with pytest.raises(ValueError, match="W: standardising it overflows"):
        mutual_information(W, R, estimator="knn", k=2)
    with pytest.raises(ValueError, match="R: standardising it overflows"):
        mutual_information(W[:, 1:], W[:, 0], estimator="knn", k=2)
