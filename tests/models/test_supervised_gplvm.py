import pytest
import torch
from torch.distributions import MultivariateNormal

from torchlatent.models.gplvm import GPLVM
from torchlatent.models.supervised_gplvm import SupervisedGPLVM
from torchlatent.relevance.ard import ard_relevance
from torchlatent.relevance.weighting import MIWeighting


def data(n=14, d=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    W = torch.randn(n, d, generator=g, dtype=torch.float64)
    R = -(0.01 + W[:, 0] ** 2 + 0.1 * torch.rand(n, generator=g, dtype=torch.float64))
    return W, R


def hand_log_likelihood(gp: GPLVM, Y: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """sum_d c_d log N(y_d | 0, K + sigma^2 I) with the SE-ARD kernel matrix built by hand."""
    X = gp.latent
    lengthscale = gp.covar_module.base_kernel.lengthscale.detach().reshape(-1)
    diff = (X[:, None, :] - X[None, :, :]) / lengthscale
    K = gp.covar_module.outputscale.detach() * torch.exp(-0.5 * (diff**2).sum(-1))
    K = K + gp.likelihood.noise.detach() * torch.eye(X.shape[0], dtype=torch.float64)
    normal = MultivariateNormal(torch.zeros(X.shape[0], dtype=torch.float64), covariance_matrix=K)
    return sum(c_d * normal.log_prob(Y[:, d]) for d, c_d in enumerate(c))


@pytest.mark.parametrize("reward_weight", [1.0, 7.5])
def test_supervised_likelihood_matches_direct_computation(reward_weight):
    W, R = data()
    model = SupervisedGPLVM(latent_dim=2, reward_weight=reward_weight, max_iter=5).fit(W, R)
    Y = model.gp.train_targets
    score = -torch.log10(-R)
    assert torch.allclose(Y[:, -1], (score - score.mean()) / score.std())
    c = torch.tensor([1.0] * W.shape[1] + [reward_weight], dtype=torch.float64)
    with torch.no_grad():
        priors = sum(p.log_prob(closure(m)).sum() for _, m, p, closure, _ in model.gp.named_priors())
        got = model.gp.log_posterior() - priors
    assert torch.allclose(got, hand_log_likelihood(model.gp, Y, c), rtol=1e-10, atol=1e-8)


def test_unit_column_weights_give_the_plain_likelihood():
    W, _ = data()
    plain = GPLVM(latent_dim=2, max_iter=5).fit(W)
    weighted = GPLVM(latent_dim=2, max_iter=5).fit(W, torch.ones(W.shape[1], dtype=torch.float64))
    assert torch.allclose(plain.latent, weighted.latent, atol=1e-10)


def test_decode_and_project_use_the_weight_outputs():
    W, R = data(n=20)
    model = SupervisedGPLVM(latent_dim=2, reward_weight=3.0, max_iter=50).fit(W, R)
    assert model.decode(model.latent).shape == W.shape and model.bounds.shape == (2, 2)
    X = model.project(W[:3])
    assert X.shape == (3, 2) and torch.isfinite(X).all()


@pytest.mark.parametrize(
    "kwargs, R, match",
    [
        ({"reward_weight": 0.0}, None, "reward_weight must be a positive number"),
        ({"reward_target": "log"}, None, "reward_target must be one of"),
        ({}, torch.ones(14), "R must be < 0 everywhere"),
        ({"reward_target": "reward"}, torch.ones(14), "R is constant"),
    ],
)
def test_bad_input(kwargs, R, match):
    W, R0 = data()
    with pytest.raises(ValueError, match=match):
        SupervisedGPLVM(**kwargs).fit(W, R0 if R is None else R)


def test_bad_column_weights():
    with pytest.raises(ValueError, match="column_weights must be"):
        GPLVM(latent_dim=2).fit(torch.randn(10, 3, dtype=torch.float64), torch.zeros(3))


@pytest.mark.parametrize("weighting", ["square", "sqrt"])
@pytest.mark.parametrize("normalisation", ["global", "column"])
def test_weighting_round_trip(weighting, normalisation):
    W, R = data(n=40)
    W = W * torch.tensor([1.0, 10.0, 0.1, 3.0], dtype=torch.float64)
    transform = MIWeighting(weighting, mi_floor=0.1, normalisation=normalisation).fit(W, R)
    Y = transform.transform(W)
    assert abs(Y.pow(2).mean().sqrt().item() - 1) < 1e-12
    assert torch.allclose(transform.untransform(Y), W)
    assert torch.allclose(MIWeighting.from_state_dict(transform.state_dict()).transform(W), Y)
    m = torch.maximum(transform.mi, 0.1 * transform.mi.max())
    assert torch.allclose(transform.factors, m**2 if weighting == "square" else m.sqrt())


def test_ard_relevance_ranks_the_reward_weight_first():
    g = torch.Generator().manual_seed(3)
    W = torch.randn(40, 6, generator=g, dtype=torch.float64)
    R = -(W[:, 2] ** 2) - 0.01
    relevance = ard_relevance(W, R)
    assert relevance.shape == (6,) and relevance.argmax().item() == 2 and (relevance > 0).all()
    assert MIWeighting("sqrt", relevance="ard").fit(W, R).mi.argmax().item() == 2
