import math

import pytest
import torch

from torchlatent import mutual_information
from torchlatent.mi import default_bins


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
        (torch.zeros(10, 2), torch.arange(10.0), {"bins": 1}, "bins"),
    ],
)
def test_bad_input(W, R, kwargs, match):
    with pytest.raises(ValueError, match=match):
        mutual_information(W, R, **kwargs)
