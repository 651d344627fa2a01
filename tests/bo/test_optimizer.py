import pytest
import torch
from gpytorch.mlls import ExactMarginalLogLikelihood

import torchlatent.bo.contextual as contextual_module
import torchlatent.bo.optimizer as optimizer_module
from torchlatent import BayesianOptimizer
from torchlatent.bo import ContextualOptimizer, optimizer_from_state_dict


def quadratic_data(n=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(n, 2, generator=g, dtype=torch.float64) * 2 - 1
    R = -((X - 0.3) ** 2).sum(-1)
    return X, R


def test_suggestion_lies_in_the_box_and_is_repeatable():
    bounds = torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64)
    X, R = quadratic_data()
    bo = BayesianOptimizer(bounds, kappa=1.0)
    bo.observe(X, R)
    x = bo.suggest()
    assert x.shape == (1, 2)
    assert (x >= bounds[0]).all() and (x <= bounds[1]).all()
    bo2 = BayesianOptimizer(bounds, kappa=1.0)
    bo2.observe(X, R)
    assert torch.equal(x, bo2.suggest())


def test_batch_suggestions():
    X, R = quadratic_data()
    bo = BayesianOptimizer(torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64))
    bo.observe(X, R)
    assert bo.suggest(q=3).shape == (3, 2)


def test_ucb_uses_kappa_squared_as_beta():
    X, R = quadratic_data()
    bo = BayesianOptimizer(torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64), kappa=2.0)
    bo.observe(X, R)
    from botorch.acquisition import UpperConfidenceBound

    acq = UpperConfidenceBound(bo.fit(), beta=bo.kappa**2)
    x = torch.tensor([[[0.1, -0.2]]], dtype=torch.float64)
    mean, std = bo.predict(x[0])
    assert torch.allclose(acq(x), mean + 2.0 * std)


def test_finds_the_optimum_of_a_quadratic():
    X, R = quadratic_data()
    bo = BayesianOptimizer(torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64), kappa=0.5)
    bo.observe(X, R)
    for _ in range(15):
        x = bo.suggest()
        bo.observe(x, -((x - 0.3) ** 2).sum(-1))
    assert bo.train_R.max() > -1e-3


def test_bad_input():
    with pytest.raises(ValueError, match="bounds"):
        BayesianOptimizer(torch.tensor([[1.0, 1.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="kappa"):
        BayesianOptimizer(torch.tensor([[0.0], [1.0]]), kappa=-1)
    bo = BayesianOptimizer(torch.tensor([[0.0], [1.0]]))
    with pytest.raises(ValueError, match="X must have 1 columns"):
        bo.observe(torch.zeros(2, 2), torch.zeros(2))
    with pytest.raises(ValueError, match="R contains NaN"):
        bo.observe(torch.zeros(2, 1), torch.tensor([0.0, float("nan")]))
    with pytest.raises(ValueError, match="at least 2 observations"):
        bo.suggest()


def _log_likelihood(model) -> float:
    mll = ExactMarginalLogLikelihood(model.likelihood, model)
    mll.train()
    with torch.no_grad():
        return float(mll(model(*model.train_inputs), model.train_targets))


def test_fit_maxiter_stops_the_fit_early_and_travels_with_the_state(monkeypatch):
    X, R = quadratic_data(n=20)
    box = torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64)
    capped, converged = BayesianOptimizer(box, fit_maxiter=2), BayesianOptimizer(box)
    for bo in (capped, converged):
        bo.observe(X, R)
    assert _log_likelihood(capped.fit()) < _log_likelihood(converged.fit()) - 1e-3
    restored = BayesianOptimizer.from_state_dict(capped.state_dict())
    assert restored.fit_maxiter == 2 and torch.equal(restored.suggest(), capped.suggest())
    contextual = ContextualOptimizer(box, context=[0.5], context_scale=0.2, fit_maxiter=3)
    assert optimizer_from_state_dict(contextual.state_dict()).fit_maxiter == 3
    seen = []
    for module in (optimizer_module, contextual_module):
        monkeypatch.setattr(module, "fit_gpytorch_mll", lambda mll, **kwargs: seen.append(kwargs))
    for bo in (BayesianOptimizer(box, fit_maxiter=5), BayesianOptimizer(box),
               ContextualOptimizer(box, context=[0.5], context_scale=0.2, fit_maxiter=6)):
        bo.observe(X, R)
        bo.fit()
    assert seen == [{"optimizer_kwargs": {"options": {"maxiter": k}}} if k else {} for k in (5, 0, 6)]
    for bad in (0, -1, 2.5):
        with pytest.raises(ValueError, match="fit_maxiter"):
            BayesianOptimizer(box, fit_maxiter=bad)
    with pytest.raises(ValueError, match="fit_maxiter needs surrogate='gp'"):
        BayesianOptimizer(box, fit_maxiter=5, surrogate="saas-map")


@pytest.mark.parametrize("surrogate, acquisition", [("saas-map", "logei"), ("gp", "logei")])
def test_surrogate_and_acquisition_options(surrogate, acquisition):
    X, R = quadratic_data()
    bounds = torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64)
    bo = BayesianOptimizer(bounds, surrogate=surrogate, acquisition=acquisition)
    bo.observe(X, R)
    x = bo.suggest()
    assert (x >= bounds[0]).all() and (x <= bounds[1]).all()
    restored = BayesianOptimizer.from_state_dict(bo.state_dict())
    assert torch.equal(restored.suggest(), x)
    with pytest.raises(ValueError, match="surrogate"):
        BayesianOptimizer(bounds, surrogate="rf")


def pure_exploration_optimizer(kappa=1.0):
    X, R = quadratic_data(n=10)
    bo = BayesianOptimizer(torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64), kappa=kappa, seed=4,
                           batch="pure-exploration")
    bo.observe(X, R)
    return bo


def test_pure_exploration_batch_starts_at_the_ucb_point_and_stays_in_the_relevant_region():
    bo = pure_exploration_optimizer()
    batch = bo.suggest(4)
    assert batch.shape == (4, 2) and (batch.abs() <= 1).all()
    assert torch.equal(batch[0], bo.suggest(1)[0])  # the first point is the plain UCB argmax
    assert torch.pdist(batch).min() > 0.05  # the later points spread out
    mean, std = bo.predict(batch)
    grid = torch.stack(torch.meshgrid(*[torch.linspace(-1, 1, 101, dtype=torch.float64)] * 2, indexing="ij"), -1)
    grid_mean, grid_std = bo.predict(grid.reshape(-1, 2))
    assert (mean + std >= (grid_mean - grid_std).max() - 1e-3).all()  # UCB >= the box's best lower bound
    again = BayesianOptimizer.from_state_dict(bo.state_dict())
    assert again.batch == "pure-exploration" and torch.equal(again.suggest(4), batch)


def test_pure_exploration_conditions_on_the_batch_with_observation_noise():
    """The fantasy model's variance is the closed-form update of the posterior on the given points:
    S(x | G) = S(x, x) - S(x, G) (S(G, G) + noise I)^-1 S(G, x)."""
    bo = pure_exploration_optimizer()
    model = bo.fit()
    from botorch.sampling import SobolQMCNormalSampler

    G = torch.tensor([[0.2, 0.1], [-0.5, 0.7]], dtype=torch.float64)
    x = torch.tensor([[0.3, 0.0], [-0.4, 0.6], [0.9, -0.9]], dtype=torch.float64)
    fantasy = model.fantasize(G, SobolQMCNormalSampler(torch.Size([1]), seed=0))
    with torch.no_grad():
        S = model.posterior(torch.cat([x, G])).mvn.covariance_matrix
        noise = model.likelihood.noise * model.outcome_transform.stdvs.squeeze() ** 2
        n = x.shape[0]
        expected = S[:n, :n] - S[:n, n:] @ torch.linalg.solve(S[n:, n:] + noise * torch.eye(2, dtype=S.dtype),
                                                              S[n:, :n])
        got = fantasy.posterior(x).variance.reshape(-1)
    assert torch.allclose(got, expected.diagonal(), rtol=1e-6, atol=1e-12)


def test_pure_exploration_options():
    bounds = torch.tensor([[0.0], [1.0]])
    with pytest.raises(ValueError, match="batch"):
        BayesianOptimizer(bounds, batch="spread")
    with pytest.raises(ValueError, match="needs acquisition='ucb'"):
        BayesianOptimizer(bounds, batch="pure-exploration", acquisition="logei")
    bo = pure_exploration_optimizer()
    with pytest.raises(ValueError, match="pending must have 2 columns, got 3"):
        bo.suggest(2, pending=torch.zeros(1, 3))
    pending = bo.suggest(1)
    batch = bo.suggest(2, pending=pending)
    greedy = BayesianOptimizer(bo.bounds, seed=4)
    greedy.observe(bo.train_X, bo.train_R)
    assert torch.equal(batch[0], greedy.suggest(1, pending=pending)[0])  # first: UCB given the pending points
    assert batch.shape == (2, 2) and torch.cdist(batch, pending).min() > 0.05
