import math

import pytest
import torch
from gpytorch.kernels import RBFKernel
from gpytorch.mlls import ExactMarginalLogLikelihood

from torchlatent import BayesianOptimizer
from torchlatent.bo import ContextualOptimizer, optimizer_from_state_dict
from torchlatent.bo.kernels import ProjectedKernel, normalised_projection, subspace_kernel
from torchlatent.bo.trust_region import lengthscales_of

D = torch.float64


def _se(x1, x2, lengthscale):
    return torch.exp(-0.5 * ((x1[:, None] - x2[None]) / lengthscale).pow(2).sum(-1))


def test_projected_kernel_is_the_base_kernel_on_the_projections():
    torch.manual_seed(0)
    P = torch.randn(5, 2, dtype=D)
    base = RBFKernel(ard_num_dims=2).to(D)
    base.lengthscale = torch.tensor([[0.7, 1.9]], dtype=D)
    x1, x2 = torch.randn(4, 5, dtype=D), torch.randn(3, 5, dtype=D)
    K = ProjectedKernel(base, P)(x1, x2).to_dense()
    assert torch.allclose(K, _se(x1 @ P, x2 @ P, base.lengthscale[0]))
    assert torch.allclose(ProjectedKernel(base, P)(x1, diag=True), torch.ones(4, dtype=D))


def test_subspace_kernel_is_the_residual_term_plus_the_latent_term():
    torch.manual_seed(1)
    P = torch.randn(4, 1, dtype=D)
    kernel = subspace_kernel(P).to(D)
    residual, latent = kernel.kernels
    residual.outputscale, latent.outputscale = 0.3, 1.7
    residual.base_kernel.lengthscale = torch.tensor([[0.5, 1.0, 2.0, 4.0]], dtype=D)
    latent.base_kernel.base_kernel.lengthscale = torch.tensor([[0.8]], dtype=D)
    x1, x2 = torch.rand(3, 4, dtype=D), torch.rand(5, 4, dtype=D)
    expected = 0.3 * _se(x1, x2, residual.base_kernel.lengthscale[0]) + 1.7 * _se(x1 @ P, x2 @ P, torch.tensor(0.8))
    assert torch.allclose(kernel(x1, x2).to_dense(), expected)


def test_normalised_projection_differs_from_the_raw_one_by_a_constant():
    torch.manual_seed(2)
    bounds = torch.tensor([[-1.0, 2.0, 0.0], [3.0, 2.5, 10.0]], dtype=D)
    V = torch.randn(3, 2, dtype=D)
    X = bounds[0] + (bounds[1] - bounds[0]) * torch.rand(6, 3, dtype=D)
    normalised = (X - bounds[0]) / (bounds[1] - bounds[0])
    difference = X @ V - normalised @ normalised_projection(V, bounds)
    assert torch.allclose(difference, difference[:1].expand(6, -1))


def _ridge_data(n=14, d=8, seed=3):
    """f(x) = -(v^T x - 0.3)^2 along one diagonal direction v of the unit cube in d dimensions."""
    g = torch.Generator().manual_seed(seed)
    v = torch.ones(d, 1, dtype=D) / d**0.5
    X = torch.rand(n, d, dtype=D, generator=g)
    return X, -((X @ v)[:, 0] - 0.3 * d**0.5) ** 2, v


def test_a_subspace_that_holds_the_reward_explains_it_better_than_ard():
    X, R, v = _ridge_data()
    box = torch.stack([torch.zeros(8), torch.ones(8)]).to(D)
    scores = {}
    for name, subspace in (("ard", None), ("subspace", v)):
        bo = BayesianOptimizer(box, subspace=subspace)
        bo.observe(X, R)
        model = bo.fit()
        model.train()
        mll = ExactMarginalLogLikelihood(model.likelihood, model)
        with torch.no_grad():
            scores[name] = float(mll(model(*model.train_inputs), model.train_targets))
    assert scores["subspace"] > scores["ard"] + 0.5
    assert lengthscales_of(model).shape == (8,)  # the residual term's, which shapes a trust region


def test_subspace_travels_with_the_state_and_bad_ones_are_refused():
    X, R, v = _ridge_data(n=6, d=3)
    box = torch.stack([torch.zeros(3), torch.ones(3)]).to(D)
    for bo in (BayesianOptimizer(box, subspace=v), ContextualOptimizer(box, [0.5], 0.2, subspace=v)):
        bo.observe(X, R)
        restored = optimizer_from_state_dict(bo.state_dict())
        assert torch.equal(restored.subspace, v) and torch.equal(restored.suggest(), bo.suggest())
    contextual = ContextualOptimizer(box, [0.5], 0.2, subspace=v)
    contextual.observe(X, R, torch.full((6, 1), 0.4, dtype=D))
    assert contextual.context_lengthscale().shape == (1,) and math.isfinite(contextual.relevance())
    for bad in (torch.ones(2, 1), torch.ones(3, 0), torch.ones(3)):
        with pytest.raises(ValueError, match="subspace"):
            BayesianOptimizer(box, subspace=bad)
    with pytest.raises(ValueError, match="subspace needs surrogate='gp'"):
        BayesianOptimizer(box, subspace=v, surrogate="saas-map")

