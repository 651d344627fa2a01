"""The method protocol, run over every registered method."""

import io

import pytest
import torch

from torchlatent import make_method, registry
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask

SMALL = {"mi-gplvm": {"latent_dim": 2}, "gplvm": {"latent_dim": 2}, "reps": {"batch": 3}, "cmaes": {"popsize": 4},
         "mi-gplvm-adaptive": {"latent_dim": 2, "refit_every": 3, "refit_iter": 10},
         "mi-gplvm-hybrid": {"latent_dim": 2, "refit_every": 3, "refit_iter": 10, "full_fit_maxiter": 10}}


@pytest.fixture(scope="module")
def problem():
    task = PointReachTask()
    data = DemoSet.from_task(task, task.demonstrations(14, n_steps=40, seed=0), n_basis=5)
    return task, data


def build(name, data, seed=0):
    return make_method(name, data.weights, data.rewards, seed=seed, n_seed=3, **SMALL.get(name, {}))


def drive(method, task, data, n, batch=1):
    """Ask/tell n proposals (in batches); returns (weights, reward) pairs."""
    seen = []
    while len(seen) < n:
        proposals = method.ask(min(batch, n - len(seen)))
        rewards = [task.rollout(data.promp.trajectory(p.weights, data.n_steps)).reward for p in proposals]
        method.tell(proposals, rewards)
        seen += [(p.weights, r) for p, r in zip(proposals, rewards)]
    return seen


METHODS = sorted(registry())


@pytest.mark.parametrize("name", METHODS)
def test_same_seed_same_proposals(problem, name):
    task, data = problem
    a = drive(build(name, data), task, data, 6)
    b = drive(build(name, data), task, data, 6)
    assert all(torch.equal(wa, wb) and ra == rb for (wa, ra), (wb, rb) in zip(a, b))
    c = drive(build(name, data, seed=1), task, data, 6)
    assert not all(torch.equal(wa, wc) for (wa, _), (wc, _) in zip(a, c))


@pytest.mark.parametrize("name", METHODS)
def test_state_dict_round_trip_mid_run_continues_identically(problem, name):
    task, data = problem
    reference = drive(build(name, data), task, data, 8)
    first = build(name, data)
    head = drive(first, task, data, 5)
    pending = first.ask(1)  # a proposal in flight is part of the state too
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    state = torch.load(buffer, weights_only=True)  # tensors, numbers and strings only
    second = build(name, data)
    second.load_state_dict(state)
    [again] = list(second.pending.values())
    assert torch.equal(again.weights, pending[0].weights)
    reward = task.rollout(data.promp.trajectory(again.weights, data.n_steps)).reward
    second.tell([again], [reward])
    tail = drive(second, task, data, 2)
    for (w, r), (w_ref, r_ref) in zip(head + [(again.weights, reward)] + tail, reference):
        assert torch.equal(w, w_ref) and r == r_ref


@pytest.mark.parametrize("name", METHODS)
def test_batches_and_bad_tells(problem, name):
    task, data = problem
    method = build(name, data)
    batch = method.ask(3)
    assert [p.id for p in batch] == [0, 1, 2] and all(p.weights.shape == (data.weights.shape[1],) for p in batch)
    assert len({tuple(p.weights.tolist()) for p in batch}) == 3
    method.tell(batch, [-1.0, -2.0, -3.0])
    with pytest.raises(ValueError, match="proposal 1 was already told"):
        method.tell([batch[1]], [-1.0])
    [next_one] = method.ask(1)
    with pytest.raises(ValueError, match="twice"):
        method.tell([next_one, next_one], [-1.0, -1.0])
    ghost = type(next_one)(99, next_one.weights, next_one.point, "search")
    with pytest.raises(ValueError, match="proposal 99 was never asked"):
        method.tell([ghost], [-1.0])
    with pytest.raises(ValueError, match="rewards contains NaN"):
        method.tell([next_one], [float("nan")])


@pytest.mark.parametrize("name", METHODS)
def test_options_are_checked_by_the_method(problem, name):
    _, data = problem
    with pytest.raises(ValueError, match="has no option 'nope'"):
        make_method(name, data.weights, data.rewards, nope=1)


def test_seeded_methods_start_with_reprojected_demos(problem):
    task, data = problem
    method = build("mi-gplvm", data)
    seeds = method.ask(3)
    assert [p.phase for p in seeds] == ["seed"] * 3
    latent = method.gplvm.latent
    assert all(torch.cdist(p.point[None], latent).min() < 1e-12 for p in seeds)
    method.tell(seeds, [-0.1, -0.2, -0.3])
    assert method.ask(1)[0].phase == "search"


def test_unknown_method_is_named(problem):
    _, data = problem
    with pytest.raises(ValueError, match="method must be one of"):
        make_method("ppo", data.weights, data.rewards)
