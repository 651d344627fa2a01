"""The quadratic-model trust-region search in a random subspace: model, step, search, state."""

import pytest
import torch

from torchlatent.methods.subspace_dfo import SubspaceDFO, quadratic_model, trust_region_step

DT = torch.float64


def quadratic(Y, c, g, H):
    return c + Y @ g + 0.5 * ((Y @ H) * Y).sum(1)


def test_p_points_recover_any_quadratic_exactly():
    k = 3
    g0 = torch.Generator().manual_seed(0)
    c, g = torch.tensor(0.7, dtype=DT), torch.randn(k, generator=g0, dtype=DT)
    A = torch.randn(k, k, generator=g0, dtype=DT)
    H = A + A.T
    Y = torch.randn(10, k, generator=g0, dtype=DT)  # p = (k+1)(k+2)/2 = 10
    c_, g_, H_ = quadratic_model(Y, quadratic(Y, c, g, H))
    assert torch.allclose(c_, c) and torch.allclose(g_, g) and torch.allclose(H_, H)


def test_the_start_points_give_the_least_frobenius_norm_model_a_diagonal_hessian():
    k = 4
    E = torch.eye(k, dtype=DT)
    Y = torch.cat([torch.zeros(1, k, dtype=DT), E, -E])
    H = torch.diag(torch.tensor([1.0, -2.0, 3.0, 0.5], dtype=DT))
    g = torch.tensor([0.1, 0.2, -0.3, 0.4], dtype=DT)
    c_, g_, H_ = quadratic_model(Y, quadratic(Y, 0.0, g, H))
    assert torch.allclose(g_, g) and torch.allclose(H_, H) and abs(float(c_)) < 1e-12


def test_fewer_points_interpolate_with_the_least_frobenius_norm():
    Y = torch.randn(6, 3, generator=torch.Generator().manual_seed(1), dtype=DT)
    f = torch.randn(6, generator=torch.Generator().manual_seed(2), dtype=DT)
    c, g, H = quadratic_model(Y, f)
    assert torch.allclose(quadratic(Y, c, g, H), f)
    rows, cols = torch.triu_indices(3, 3)  # no other interpolant has a smaller ||H||_F: perturb along the null space
    basis = torch.cat([torch.ones(6, 1, dtype=DT), Y, Y[:, rows] * Y[:, cols] * torch.where(rows == cols, 0.5, 1.0)], 1)
    null = torch.linalg.svd(basis)[2][6:]
    for direction in null:
        for sign in (1.0, -1.0):
            H2 = H.clone()
            H2[rows, cols] += sign * 1e-2 * direction[4:]
            H2 = torch.triu(H2) + torch.triu(H2, 1).T
            assert torch.linalg.matrix_norm(H2) >= torch.linalg.matrix_norm(H) - 1e-9


def test_trust_region_step_is_the_newton_step_inside_and_the_best_point_of_the_ball_otherwise():
    H = torch.diag(torch.tensor([2.0, 4.0], dtype=DT))
    g = torch.tensor([1.0, -2.0], dtype=DT)
    assert torch.allclose(trust_region_step(g, H, 10.0), torch.tensor([-0.5, 0.5], dtype=DT))
    assert torch.allclose(trust_region_step(g, torch.zeros(2, 2, dtype=DT), 1.0), -g / g.norm())
    generator = torch.Generator().manual_seed(3)
    for _ in range(5):
        A = torch.randn(3, 3, generator=generator, dtype=DT)
        H, g = A + A.T, torch.randn(3, generator=generator, dtype=DT)
        s = trust_region_step(g, H, 0.7)
        directions = torch.randn(20000, 3, generator=generator, dtype=DT)
        radii = 0.7 * torch.rand(20000, 1, generator=generator, dtype=DT) ** (1 / 3)
        samples = radii * directions / directions.norm(dim=1, keepdim=True)  # uniform in the ball
        assert float(s.norm()) <= 0.7 + 1e-9
        assert float(quadratic(s[None], 0.0, g, H)[0]) <= float(quadratic(samples, 0.0, g, H).min()) + 1e-9


def test_it_finds_the_maximum_of_a_low_rank_quadratic_in_many_dimensions():
    D = 20
    generator = torch.Generator().manual_seed(4)
    A, b = torch.randn(3, D, generator=generator, dtype=DT), torch.randn(3, generator=generator, dtype=DT)
    reward = lambda x: -float((A @ x - b).square().sum())
    x0 = torch.zeros(D, dtype=DT)
    search = SubspaceDFO(x0, reward(x0), dims=5, radius=0.5, seed=0)
    kinds = []
    for _ in range(40):
        x, kind = search.ask()
        kinds.append(kind)
        search.tell(x, reward(x), planned=True)
    assert kinds[:10] == ["start"] * 10 and -float(search.R.max()) < 1e-8 * -reward(x0)


def test_state_round_trip_continues_exactly_and_points_stay_in_the_subspace():
    D = 8
    reward = lambda x: -float((x[:3] - 1).square().sum())
    x0 = torch.zeros(D, dtype=DT)
    search = SubspaceDFO(x0, reward(x0), dims=4, radius=0.3, seed=5)
    for _ in range(12):
        x, _ = search.ask()
        search.tell(x, reward(x), planned=True)
    copy = SubspaceDFO.from_state_dict(search.state_dict())
    for _ in range(5):
        (x, kind), (y, kind2) = search.ask(), copy.ask()
        assert torch.equal(x, y) and kind == kind2
        assert torch.allclose(search.point(search.coordinates(x)), x)
        search.tell(x, reward(x), planned=True)
        copy.tell(y, reward(y), planned=True)


def test_a_collapsed_radius_expires():
    search = SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, dims=2, radius=1.0, radius_min=0.2)
    for _ in range(30):  # a flat reward: every step fails and the radius halves
        x, _ = search.ask()
        search.tell(x, 0.0, planned=True)
        if search.expired:
            break
    assert search.expired and search.radius < 0.2


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="dims"):
        SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, dims=0)
    with pytest.raises(ValueError, match="radius"):
        SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, radius=0.0)
    with pytest.raises(ValueError, match="centre"):
        SubspaceDFO(torch.zeros(3, 2, dtype=DT), 0.0)
    with pytest.raises(ValueError, match="start"):
        SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, start="minus")
    with pytest.raises(ValueError, match="directions"):
        SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, dims=2, directions=torch.ones(4, 1, dtype=DT))
    with pytest.raises(ValueError, match="directions"):
        SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, dims=1, directions=torch.eye(3, dtype=DT)[:, :2])
    with pytest.raises(ValueError, match="linearly independent"):
        SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, dims=2, directions=torch.ones(3, 2, dtype=DT))


def test_plus_start_takes_one_point_per_direction_then_steps_up_the_linear_model():
    search = SubspaceDFO(torch.zeros(5, dtype=DT), 0.0, dims=3, radius=0.5, seed=1, start="plus")
    gradient = torch.tensor([1.0, -2.0, 0.5, 0.0, 3.0], dtype=DT)
    starts = []
    for _ in range(3):
        x, kind = search.ask()
        starts.append(search.coordinates(x))
        assert kind == "start"
        search.tell(x, float(gradient @ x), planned=True)
    assert torch.allclose(torch.stack(starts), 0.5 * torch.eye(3, dtype=DT), atol=1e-12)
    x, kind = search.ask()  # a linear reward: the step is the projected gradient to the ball's edge
    projected = search.basis.T @ gradient
    expected = search.centre + 0.5 * projected / projected.norm()
    assert kind == "step" and torch.allclose(search.coordinates(x), expected, atol=1e-9)


def test_given_directions_span_the_first_basis_columns_and_the_rest_is_orthonormal():
    directions = torch.randn(8, 2, dtype=DT, generator=torch.Generator().manual_seed(3))
    search = SubspaceDFO(torch.zeros(8, dtype=DT), 0.0, dims=5, seed=4, directions=directions)
    V = search.basis
    assert torch.allclose(V.T @ V, torch.eye(5, dtype=DT), atol=1e-12)
    first = V[:, :2]
    assert torch.allclose(first @ (first.T @ directions), directions, atol=1e-12)  # they span the directions
    other = SubspaceDFO(torch.zeros(8, dtype=DT), 0.0, dims=5, seed=5, directions=directions).basis
    assert torch.allclose(other[:, :2].abs(), first.abs()) and not torch.allclose(other[:, 2:].abs(), V[:, 2:].abs())


@pytest.mark.parametrize("g0", [-1e-12, 0.0, 1e-12])
def test_hard_case_steps_to_the_edge_along_the_negative_curvature(g0):
    H = torch.diag(torch.tensor([-1.0, 1.0], dtype=DT))
    s = trust_region_step(torch.tensor([g0, 0.0], dtype=DT), H, 1.0)
    assert abs(float(s.norm()) - 1.0) < 1e-9 and abs(abs(float(s[0])) - 1.0) < 1e-9  # value -1/2, the minimum


def test_start_points_surround_the_first_centre_even_after_an_improvement():
    reward = lambda x: -float((x - torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=DT)).square().sum())
    x0 = torch.zeros(4, dtype=DT)
    search = SubspaceDFO(x0, reward(x0), dims=2, radius=0.5, seed=1)
    starts = []
    while search.queue:
        x, kind = search.ask()
        starts.append(search.coordinates(x))
        search.tell(x, reward(x), planned=True)
    assert torch.allclose(torch.stack(starts).abs(), 0.5 * torch.tensor([[1.0, 0], [1, 0], [0, 1], [0, 1]], dtype=DT))


def test_unplanned_points_enter_the_model_but_leave_the_plan_and_the_radius():
    reward = lambda x: -float((x[:2] - 0.3).square().sum())
    x0 = torch.zeros(5, dtype=DT)
    a, b = (SubspaceDFO(x0, reward(x0), dims=3, radius=0.4, seed=2) for _ in range(2))
    for _ in range(8):
        (x, _), (y, _) = a.ask(), b.ask()
        assert torch.equal(x, y)
        a.tell(x, reward(x), planned=True)
        b.tell(y, reward(y), planned=True)
    (x, kind), _, other = a.ask(), b.ask(), a.point(a.centre + 0.1)
    a.tell(other, reward(other))  # an unplanned point told first ...
    assert torch.equal(a.ask()[0], x) and a.queue == [] and kind == "step"  # ... the plan stands
    a.tell(x, reward(x), planned=True)
    b.tell(x, reward(x), planned=True)
    b.tell(other, reward(other))
    assert a.radius == b.radius and torch.equal(a.R.sort().values, b.R.sort().values)  # the order does not matter
    with pytest.raises(ValueError, match="planned"):
        a.tell(other, reward(other), planned=True)


def test_a_non_finite_reward_is_named():
    search = SubspaceDFO(torch.zeros(3, dtype=DT), 0.0, dims=2)
    x, _ = search.ask()
    with pytest.raises(ValueError, match="reward must be finite"):
        search.tell(x, float("-inf"), planned=True)
