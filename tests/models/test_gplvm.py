import pytest
import torch

from torchlatent import MIGPLVM


def latent_data(n=40, d=12, q=2, noise=0.01, seed=0):
    g = torch.Generator().manual_seed(seed)
    Z = torch.randn(n, q, generator=g, dtype=torch.float64)
    A = torch.randn(q, d, generator=g, dtype=torch.float64)
    W = torch.sin(Z) @ A + noise * torch.randn(n, d, generator=g, dtype=torch.float64)
    R = -((Z[:, 0] - 0.3) ** 2)
    return W, R, Z


def test_shapes_and_box():
    W, R, _ = latent_data()
    gplvm = MIGPLVM(latent_dim=3).fit(W, R)
    assert gplvm.latent.shape == (40, 3)
    assert gplvm.bounds.shape == (2, 3)
    assert (gplvm.latent >= gplvm.bounds[0]).all() and (gplvm.latent <= gplvm.bounds[1]).all()
    assert torch.equal(gplvm.bounds[0], gplvm.latent.min(0).values)
    assert gplvm.decode(gplvm.latent[:5]).shape == (5, 12)
    assert gplvm.decode(gplvm.latent[0]).shape == (12,)


def test_decode_of_latent_equals_reprojection():
    W, R, _ = latent_data()
    gplvm = MIGPLVM(latent_dim=2).fit(W, R)
    assert torch.allclose(gplvm.decode(gplvm.latent), gplvm.reprojection())


@pytest.mark.parametrize("weighting", ["none", "sqrt"])
def test_full_latent_dimension_recovers_data_to_noise_level(weighting):
    W, R, _ = latent_data(n=30, d=4, noise=0.0)
    W = W + 1e-3 * torch.randn(W.shape, generator=torch.Generator().manual_seed(9), dtype=W.dtype)
    gplvm = MIGPLVM(latent_dim=4, weighting=weighting, mi_floor=1.0).fit(W, R)
    rms_error = (gplvm.reprojection() - W).pow(2).mean().sqrt()
    assert rms_error < 1e-3  # the added noise's standard deviation


def test_decoding_between_training_points_interpolates():
    """Guards against collapsed lengthscales: midpoints must not fall back to the mean."""
    W, R, _ = latent_data(n=50, d=10, q=2, noise=0.005, seed=3)
    gplvm = MIGPLVM(latent_dim=2, weighting="none").fit(W, R)
    X = gplvm.latent
    nearest = torch.cdist(X, X).fill_diagonal_(float("inf")).argmin(1)
    mid = 0.5 * (X + X[nearest])
    decoded = gplvm.decode(mid)
    expected = 0.5 * (W + W[nearest])
    to_expected = (decoded - expected).norm(dim=1)
    to_mean = (decoded - W.mean(0)).norm(dim=1)
    assert (to_expected < to_mean).float().mean() > 0.9


def test_weighting_factors():
    W, R, _ = latent_data()
    sqrt = MIGPLVM(latent_dim=2, weighting="sqrt", mi_floor=0.0).fit(W, R)
    linear = MIGPLVM(latent_dim=2, weighting="linear", mi_floor=0.0).fit(W, R)
    none = MIGPLVM(latent_dim=2, weighting="none").fit(W, R)
    assert torch.allclose(sqrt.factors, sqrt.mi.sqrt())
    assert torch.allclose(linear.factors, linear.mi)
    assert torch.equal(none.factors, torch.ones(12, dtype=torch.float64))


def test_floor_keeps_every_dimension_and_zero_mi_dims_decode_to_mean():
    W, R, _ = latent_data()
    W = torch.cat([W, torch.randn(40, 1, generator=torch.Generator().manual_seed(4), dtype=W.dtype)], 1)
    floored = MIGPLVM(latent_dim=2, mi_floor=0.1).fit(W, R)
    assert (floored.factors >= (0.1 * floored.mi.max()).sqrt() - 1e-12).all()
    unfloored = MIGPLVM(latent_dim=2, mi_floor=0.0, mi_options={"correction": "permutation"}).fit(W, R)
    zero = unfloored.mi == 0
    assert zero.any()
    decoded = unfloored.decode(unfloored.latent)
    assert torch.allclose(decoded[:, zero], W.mean(0)[zero].expand(40, -1))


def test_same_input_same_fit():
    W, R, _ = latent_data()
    a = MIGPLVM(latent_dim=2).fit(W, R).latent
    b = MIGPLVM(latent_dim=2).fit(W, R).latent
    assert torch.equal(a, b)


@pytest.mark.parametrize(
    "kwargs, W, R, match",
    [
        ({"latent_dim": 4}, torch.randn(5, 10), torch.randn(5), "at least latent_dim \\+ 2"),
        ({"latent_dim": 11}, torch.randn(20, 10), torch.randn(20), "latent_dim=11 exceeds"),
        ({}, torch.randn(20, 10), torch.ones(20), "all mutual informations are 0"),
        ({}, torch.randn(20), torch.randn(20), "W must have rank 2"),
        ({}, torch.randn(20, 10), torch.full((20,), float("nan")), "R contains NaN"),
        ({}, torch.randn(20, 10), torch.randn(19), "R has 19"),
    ],
)
def test_bad_input(kwargs, W, R, match):
    with pytest.raises(ValueError, match=match):
        MIGPLVM(**kwargs).fit(W, R)


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="weighting"):
        MIGPLVM(weighting="cube")
    with pytest.raises(ValueError, match="relevance"):
        MIGPLVM(relevance="gradient")
    with pytest.raises(ValueError, match="normalisation"):
        MIGPLVM(normalisation="rows")
    with pytest.raises(ValueError, match="latent_dim"):
        MIGPLVM(latent_dim=0)
    with pytest.raises(ValueError, match="mi_floor"):
        MIGPLVM(mi_floor=2.0)


def test_constant_rewards_allowed_without_mi():
    W, _, _ = latent_data()
    gplvm = MIGPLVM(latent_dim=2, weighting="none").fit(W, torch.ones(40))
    assert gplvm.latent.shape == (40, 2)


def test_log_likelihood_is_eq10_sum_of_column_gaussians():
    """log p(Y | X) = sum_d log N(y_:,d | 0, K + s^2 I), checked against gpytorch's Gaussian."""
    import gpytorch

    W, R, _ = latent_data(n=15, d=6)
    gp = MIGPLVM(latent_dim=2, max_iter=5).fit(W, R).gp
    with torch.no_grad():
        total = gp.log_posterior()
        X = gp.latent_variable.X
        latent_prior = torch.distributions.Normal(0.0, 1.0).log_prob(X).sum()
        priors = [name for name, *_ in gp.named_priors()]
        assert priors[-1] == "latent_variable.prior_x"  # the latent prior is registered, not added by hand
        hyper = sum(prior.log_prob(closure(module)).sum() for name, module, prior, closure, _ in gp.named_priors()
                    if not name.startswith("latent_variable"))
        K = gp.covar_module(X).to_dense() + gp.likelihood.noise * torch.eye(15, dtype=W.dtype)
        mvn = gpytorch.distributions.MultivariateNormal(torch.zeros(15, dtype=W.dtype), K)
        expected = sum(mvn.log_prob(column) for column in gp.train_targets.T)
    assert torch.allclose(total - latent_prior - hyper, expected, rtol=1e-10)


def test_mi_weighting_round_trip():
    from torchlatent import MIWeighting

    W, R, _ = latent_data(n=30, d=6)
    for weighting in ("sqrt", "linear", "none"):
        transform = MIWeighting(weighting, mi_floor=0.05).fit(W, R)
        Y = transform.transform(W)
        assert torch.allclose(Y.pow(2).mean(), torch.tensor(1.0, dtype=W.dtype))
        assert torch.allclose(transform.untransform(Y), W, atol=1e-12)
        restored = MIWeighting.from_state_dict(transform.state_dict())
        assert torch.equal(restored.transform(W), Y)


def test_project_places_training_data_where_the_fit_did():
    W, R, _ = latent_data(n=40, d=12, q=2, noise=0.005, seed=5)
    gplvm = MIGPLVM(latent_dim=2).fit(W, R)
    projected = gplvm.project(W[:10])
    assert projected.shape == (10, 2) and torch.isfinite(projected).all()
    train_error = (gplvm.reprojection()[:10] - W[:10]).norm(dim=1)
    projected_error = (gplvm.decode(projected) - W[:10]).norm(dim=1)
    assert (projected_error <= train_error * 1.5 + 1e-3).all()
    assert all(p.grad is None for p in gplvm.gp.parameters())
    with pytest.raises(ValueError, match="W must have 12 columns"):
        gplvm.project(torch.zeros(2, 5))
