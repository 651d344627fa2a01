"""ProMP.condition: Gaussian conditioning on via-points (Paraschos et al. 2013) against the
information-form closed form and against the movement_primitives package."""

import math

import numpy as np
import pytest
import torch

from torchlatent import ProMP
from torchlatent.primitives.promp import basis_at

F64 = torch.float64


@pytest.fixture(scope="module")
def promp():
    """A ProMP (7 basis functions, 2 DoF, the peer's basis width) with a well-conditioned random
    weight distribution."""
    g = torch.Generator().manual_seed(0)
    model = ProMP(n_basis=7, width=math.sqrt(-1.0 / (8.0 * 7**2 * math.log(0.7))))
    model.fit(torch.zeros(2, 30, 2, dtype=F64))  # sets the layout; the distribution is set below
    A = torch.randn(14, 14, generator=g, dtype=F64)
    model.mu_w = torch.cat([torch.full((7,), 0.5, dtype=F64), torch.full((7,), -0.2, dtype=F64)])
    model.mu_w = model.mu_w + 0.05 * torch.randn(14, generator=g, dtype=F64)
    model.Sigma_w = 0.01 * (A @ A.T / 14 + 0.1 * torch.eye(14, dtype=F64))
    return model


def rows(model: ProMP, t, dims) -> torch.Tensor:
    """H: the rows of Psi_t^T of ``dims`` at the phases t, written out entry by entry."""
    phi = basis_at(torch.as_tensor(t, dtype=F64).reshape(-1), model.n_basis, model.width)
    H = []
    for k in range(phi.shape[0]):
        for d in dims:
            row = torch.zeros(model.n_weights, dtype=F64)
            row[d * model.n_basis:(d + 1) * model.n_basis] = phi[k]
            H.append(row)
    return torch.stack(H)


def information_form(model: ProMP, H, y, Sigma_y):
    """The posterior of w ~ N(mu_w, Sigma_w) given y = H w + N(0, Sigma_y), in information form."""
    P = torch.linalg.inv(model.Sigma_w)
    S_inv = torch.linalg.inv(Sigma_y)
    cov = torch.linalg.inv(P + H.T @ S_inv @ H)
    return cov @ (P @ model.mu_w + H.T @ S_inv @ y), cov


@pytest.mark.parametrize("t, y, dims", [
    (0.3, [0.55, -0.1], None),
    ([0.2, 0.5, 0.9], [[0.5, -0.2], [0.6, -0.25], [0.45, -0.15]], None),
    ([0.4, 0.7], [[0.52], [0.58]], [0]),
])
def test_condition_matches_the_closed_form(promp, t, y, dims):
    y = torch.tensor(y, dtype=F64)
    dims_ = list(range(promp.n_dof)) if dims is None else dims
    H = rows(promp, t, dims_)
    Sigma_y = 1e-3 * torch.eye(H.shape[0], dtype=F64)
    mean, cov = information_form(promp, H, y.reshape(-1), Sigma_y)
    conditioned = promp.condition(t, y, Sigma_y=1e-3, dims=dims)
    assert (conditioned.mu_w - mean).abs().max() < 1e-8
    assert (conditioned.Sigma_w - cov).abs().max() < 1e-8
    assert torch.equal(conditioned.Sigma_z, promp.Sigma_z) and promp.mu_w is not conditioned.mu_w


def test_exact_via_points_are_passed_and_leave_no_variance_there(promp):
    t, y = torch.tensor([0.25, 0.75], dtype=F64), torch.tensor([[0.6, -0.1], [0.4, -0.3]], dtype=F64)
    conditioned = promp.condition(t, y)
    H = rows(promp, t, [0, 1])
    assert (H @ conditioned.mu_w - y.reshape(-1)).abs().max() < 1e-10
    assert (H @ conditioned.Sigma_w @ H.T).abs().max() < 1e-10
    path = conditioned.trajectory(conditioned.mu_w, 101)  # phase 0.25 and 0.75 are steps 25 and 75
    assert (path[[25, 75]] - y).abs().max() < 1e-10
    # one via-point after the other is the same as both at once
    chained = promp.condition(t[:1], y[:1], Sigma_y=1e-4).condition(t[1:], y[1:], Sigma_y=1e-4)
    joint = promp.condition(t, y, Sigma_y=1e-4)
    assert (chained.mu_w - joint.mu_w).abs().max() < 1e-8 and (chained.Sigma_w - joint.Sigma_w).abs().max() < 1e-8


def test_condition_matches_movement_primitives(promp):
    peer_module = pytest.importorskip("movement_primitives.promp")
    peer = peer_module.ProMP(n_dims=2, n_weights_per_dim=7)
    peer.from_weight_distribution(promp.mu_w.numpy().copy(), promp.Sigma_w.numpy().copy())
    via = [(0.3, np.array([0.55, -0.1])), (0.8, np.array([0.45, -0.3]))]
    for t, y in via:
        peer = peer.condition_position(y, y_cov=1e-4 * np.eye(2), t=t)
    ours = promp.condition([t for t, _ in via], np.stack([y for _, y in via]), Sigma_y=1e-4)
    assert np.abs(ours.mu_w.numpy() - peer.weight_mean).max() < 1e-8
    assert np.abs(ours.Sigma_w.numpy() - peer.weight_cov).max() < 1e-8


@pytest.mark.parametrize("kwargs, message", [
    ({"t": 1.5, "y": [0.5, 0.0]}, "t must lie in"),
    ({"t": 0.5, "y": [0.5]}, r"y must have shape \(1, 2\) or \(2,\)"),
    ({"t": [0.2, 0.5], "y": [0.5, 0.0]}, r"y must have shape \(2, 2\)"),
    ({"t": 0.5, "y": [0.5], "dims": [3]}, "dims must list distinct DoFs"),
    ({"t": 0.5, "y": [0.5, 0.0], "Sigma_y": torch.zeros(3, 3)}, "Sigma_y must be a variance"),
    ({"t": 0.5, "y": [0.5, 0.0], "Sigma_y": -1.0}, "positive semi-definite"),
    ({"t": 0.5, "y": [float("nan"), 0.0]}, "y contains NaN"),
])
def test_bad_via_points_are_refused(promp, kwargs, message):
    with pytest.raises(ValueError, match=message):
        promp.condition(**kwargs)


def test_a_degenerate_via_point_asks_for_a_positive_Sigma_y(promp):
    with pytest.raises(ValueError, match="pass a positive Sigma_y"):
        promp.condition([0.5, 0.5], [[0.5, 0.0], [0.5, 0.0]])  # the same via-point twice, exactly
    promp.condition([0.5, 0.5], [[0.5, 0.0], [0.5, 0.0]], Sigma_y=1e-6)
