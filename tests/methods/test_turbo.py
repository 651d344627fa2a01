import io

import pytest
import torch

from torchlatent import make_method, registry
from torchlatent.cli.config import load_config
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask
from torchlatent.testing import drive, reward_of


@pytest.fixture(scope="module")
def setting():
    task = PointReachTask()
    return task, DemoSet.from_task(task, task.demonstrations(12, n_steps=40, seed=0), n_basis=4)


def test_registered_with_a_config_section():
    assert "turbo-full" in registry()
    assert load_config(overrides=["method.name=turbo-full", "method.turbo_full.n_candidates=50"])["method"][
        "turbo_full"]["n_candidates"] == 50


def test_seeds_with_demos_then_searches_in_the_trust_region(setting):
    task, data = setting
    method = make_method("turbo-full", data.weights, data.rewards, seed=0, n_seed=4, n_candidates=64)
    proposals = drive(method, task, data, 7)
    assert [p.phase for p in proposals] == ["seed"] * 4 + ["search"] * 3
    for p in proposals[:4]:
        assert (data.weights == p.weights).all(1).any()
    low, high = data.weights.min(0).values, data.weights.max(0).values
    for p in proposals[4:]:
        assert torch.equal(p.point, p.weights)
        assert ((p.weights >= low - 1e-9) & (p.weights <= high + 1e-9)).all()
    assert method.region.failure_tolerance == data.weights.shape[1]  # ceil(max(4, D) / 1)


def test_failures_halve_the_region_and_a_collapse_restarts(setting):
    task, data = setting
    method = make_method("turbo-full", data.weights, data.rewards, seed=0, n_seed=3, n_candidates=32,
                         failure_tolerance=1)
    drive(method, task, data, 3)
    lengths = []
    for _ in range(7):
        [p] = method.ask()
        method.tell([p], [-10.0])
        lengths.append(method.region.length)
    assert lengths[:6] == [0.8 / 2**k for k in range(1, 7)]
    assert method.region.n_restarts == 1 and method.region.length == 0.8 and method.train_R.numel() == 0
    restart = method.ask(3)  # a fresh Sobol design of n_seed points in the domain
    assert [p.phase for p in restart] == ["search"] * 3 and method.design.shape[0] == 0


def test_state_dict_round_trip_continues_exactly(setting):
    task, data = setting
    kwargs = dict(seed=1, n_seed=4, n_candidates=64)
    reference = drive(make_method("turbo-full", data.weights, data.rewards, **kwargs), task, data, 8, batch=2)
    first = make_method("turbo-full", data.weights, data.rewards, **kwargs)
    half = drive(first, task, data, 4, batch=2) + first.ask(2)
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    second = make_method("turbo-full", data.weights, data.rewards, **kwargs)
    second.load_state_dict(torch.load(buffer, weights_only=True))
    pending = [second.pending[p.id] for p in half[4:]]
    second.tell(pending, [reward_of(task, data, p.weights) for p in pending])
    rest = drive(second, task, data, 2, batch=2)
    for a, b in zip(reference, half + rest, strict=True):
        assert a.id == b.id and torch.equal(a.weights, b.weights)


def test_batch_proposals_are_distinct(setting):
    task, data = setting
    method = make_method("turbo-full", data.weights, data.rewards, seed=0, n_seed=4, n_candidates=64)
    drive(method, task, data, 4)
    batch = method.ask(3)
    assert len({tuple(p.weights.tolist()) for p in batch}) == 3


def test_options_are_checked():
    W, R = torch.randn(8, 5, dtype=torch.float64), torch.randn(8, dtype=torch.float64)
    for options, name in [({"n_candidates": 0}, "n_candidates"), ({"length_init": 3.0}, "length_init"),
                          ({"box_margin": -1.0}, "box_margin"), ({"failure_tolerance": -2}, "failure_tolerance")]:
        with pytest.raises(ValueError, match=name):
            make_method("turbo-full", W, R, n_seed=4, **options)


def test_runs_through_the_driver():
    from torchlatent import optimize

    task = PointReachTask()
    history = optimize(task, task.demonstrations(12, n_steps=40, seed=0), method="turbo-full", budget=2, n_seed=4,
                       n_basis=4, progress=False, n_candidates=32)
    assert [r.phase for r in history.records] == ["seed"] * 4 + ["search"] * 2
