import math

import pytest
import torch

from torchlatent import ProMP
from torchlatent.primitives.promp import phase_basis


def test_basis_is_normalised_and_shaped():
    phi = phase_basis(50, 11, 0.1)
    assert phi.shape == (50, 11)
    assert torch.allclose(phi.sum(-1), torch.ones(50, dtype=phi.dtype))


def test_fit_recovers_known_weights():
    g = torch.Generator().manual_seed(0)
    promp = ProMP(n_basis=11)
    promp.fit(torch.zeros(2, 60, 3, dtype=torch.float64))  # sets the DoF count
    W_true = torch.randn(5, 33, generator=g, dtype=torch.float64)
    demos = promp.trajectory(W_true, 60)
    W = promp.fit(demos)
    assert W.shape == (5, 33)
    assert (promp.trajectory(W, 60) - demos).abs().max() < 1e-8
    assert (W - W_true).abs().max() < 1e-5


def test_weight_layout_is_dof_major():
    promp = ProMP(n_basis=5)
    demos = torch.zeros(1, 30, 2, dtype=torch.float64)
    demos[0, :, 1] = 1.0
    W = promp.fit(demos)
    assert torch.allclose(W[0, :5], torch.zeros(5, dtype=W.dtype), atol=1e-8)
    assert torch.allclose(W[0, 5:], torch.ones(5, dtype=W.dtype), atol=1e-6)


def test_ml_estimates_and_different_lengths():
    g = torch.Generator().manual_seed(1)
    promp = ProMP(n_basis=6)
    promp.fit(torch.zeros(2, 40, 1, dtype=torch.float64))
    W_true = torch.randn(8, 6, generator=g, dtype=torch.float64)
    demos = [promp.trajectory(w, n) for w, n in zip(W_true, [30, 40, 55, 70, 35, 45, 60, 80])]
    W = promp.fit(demos)
    assert (W - W_true).abs().max() < 1e-5
    assert torch.allclose(promp.mu_w, W.mean(0))
    centred = W - W.mean(0)
    assert torch.allclose(promp.Sigma_w, centred.T @ centred / 8)
    assert promp.Sigma_z.shape == (1, 1) and promp.Sigma_z.item() < 1e-12


def test_log_prob_matches_closed_form_single_step_gaussian():
    g = torch.Generator().manual_seed(2)
    promp = ProMP(n_basis=4)
    demos = torch.randn(20, 10, 1, generator=g, dtype=torch.float64).cumsum(1)
    promp.fit(demos)
    z = demos[0]
    phi = promp.basis(10)
    total = 0.0
    for t in range(10):
        mean = phi[t] @ promp.mu_w
        var = promp.Sigma_z[0, 0] + phi[t] @ promp.Sigma_w @ phi[t] + 1e-12
        total += -0.5 * (math.log(2 * math.pi * var.item()) + ((z[t, 0] - mean) ** 2 / var).item())
    assert promp.log_prob(z).item() == pytest.approx(total, rel=1e-12)


def test_sample_statistics():
    g = torch.Generator().manual_seed(3)
    promp = ProMP(n_basis=5)
    promp.fit(torch.randn(30, 20, 2, generator=g, dtype=torch.float64))
    samples = promp.sample(20000, generator=torch.Generator().manual_seed(0))
    assert samples.shape == (20000, 10)
    assert (samples.mean(0) - promp.mu_w).abs().max() < 0.05


@pytest.mark.parametrize(
    "demos, match",
    [
        (torch.zeros(3, 10), "rank 3"),
        (torch.full((2, 10, 3), float("nan")), "NaN"),
        ([torch.zeros(10, 3), torch.zeros(10, 2)], r"trajectories\[1\]"),
    ],
)
def test_bad_input(demos, match):
    with pytest.raises(ValueError, match=match):
        ProMP().fit(demos)


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_basis"):
        ProMP(n_basis=1)
    with pytest.raises(ValueError, match="width"):
        ProMP(width=-1.0)
    promp = ProMP(n_basis=3)
    promp.fit(torch.zeros(2, 10, 2))
    with pytest.raises(ValueError, match="weights"):
        promp.trajectory(torch.zeros(5), 10)


def test_weights_leave_the_fit_untouched():
    g = torch.Generator().manual_seed(4)
    promp = ProMP(n_basis=5)
    W = promp.fit(torch.randn(6, 30, 2, generator=g, dtype=torch.float64))
    mu = promp.mu_w.clone()
    other = torch.randn(3, 30, 2, generator=g, dtype=torch.float64)
    assert promp.weights(other).shape == (3, 10)
    assert torch.equal(promp.mu_w, mu)
    assert torch.allclose(promp.weights(promp.trajectory(W, 30)), W, atol=1e-6)
    with pytest.raises(ValueError, match="fitted to 2"):
        promp.weights(torch.zeros(2, 30, 3))


def test_overflowing_values_are_rejected():
    with pytest.raises(ValueError, match=r"trajectories\[0\] has values too large"):
        ProMP(n_basis=4).fit(torch.full((1, 20, 1), 1.5e308, dtype=torch.float64))
