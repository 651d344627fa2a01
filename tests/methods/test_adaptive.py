import io
import subprocess
import sys

import pytest
import torch

from torchlatent import make_method, registry
from torchlatent.bo.trust_region import TrustRegion
from torchlatent.methods.adaptive import rank_weights
from torchlatent.models.bayesian_gplvm import BayesianMIGPLVM
from torchlatent.models.gplvm import MIGPLVM
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask
from torchlatent.testing import drive, reward_of

SMALL = {"latent_dim": 2, "refit_every": 3, "refit_iter": 10, "explore": "residual", "residual_dim": 2}


@pytest.fixture(scope="module")
def setting():
    task = PointReachTask(target=(0.5, 0.0, -0.03))  # below every demo's lowest point
    data = DemoSet.from_task(PointReachTask(), PointReachTask().demonstrations(16, n_steps=40, seed=0), n_basis=5)
    return task, data


def test_registered_with_its_options():
    cls = registry()["mi-gplvm-adaptive"]
    assert cls.defaults()["explore"] == "none" and cls.defaults()["trust_region"] is True
    assert set(registry()["mi-gplvm"].OPTIONS) < set(cls.OPTIONS)


def test_every_step_off_is_mi_gplvm(setting):
    task, data = setting
    off = {"refit_every": 0, "explore": "none", "trust_region": False, "reward_transform": "none"}
    a = make_method("mi-gplvm", data.weights, data.rewards, seed=3, n_seed=4, latent_dim=2)
    b = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=3, n_seed=4, latent_dim=2, **off)
    for pa, pb in zip(drive(a, task, data, 7), drive(b, task, data, 7)):
        assert torch.equal(pa.weights, pb.weights) and torch.equal(pa.point, pb.point)


def test_refit_keeps_every_observation(setting):
    task, data = setting
    method = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=0, n_seed=4, **SMALL)
    proposals = drive(method, task, data, 9, batch=2)  # refits after tells 4, 8 (every >= 3 tells)
    rewards = torch.tensor([reward_of(task, data, p.weights) for p in proposals], dtype=torch.float64)
    assert method.n_fitted == 8 and method.embedding.latent.shape[0] == 16 + 8
    surrogate = method.surrogate
    assert surrogate.train_X.shape == (9, 2 + 2)
    assert torch.equal(surrogate.train_R, -torch.log(-rewards))  # reward_transform="log"
    assert torch.equal(method.obs_R, rewards)
    assert torch.equal(method.obs_W, torch.stack([p.weights for p in proposals]))
    # carried points: the fitted latent points of the rollouts, and their residual coordinates
    assert torch.equal(surrogate.train_X[:8, :2], method.embedding.latent[16:])
    assert torch.allclose(method.decode(surrogate.train_X[:8]), method.obs_W[:8], atol=0.1 * method.obs_W.abs().max())


def test_refit_warm_starts_with_rank_weights(setting):
    task, data = setting
    method = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=0, n_seed=4, **SMALL)
    drive(method, task, data, 3)
    weights = method.embedding.gp.point_weights
    R = torch.cat([data.rewards, method.obs_R])
    assert weights.shape == (19,) and torch.equal(weights, rank_weights(R, SMALL.get("rank_k", 0.1)))
    assert weights[R.argmax()] == 1.0 and weights[R.argmin()] == weights.min()


def test_rank_weights():
    w = rank_weights(torch.tensor([-3.0, -1.0, -2.0, -1.0], dtype=torch.float64), k=0.5)
    # ranks 3, 0, 2, 1 (ties: earlier first); 1 / (2 + rank), scaled by 2
    assert torch.allclose(w, torch.tensor([2 / 5, 1.0, 2 / 4, 2 / 3], dtype=torch.float64))


def _in_demo_box(method, proposal):
    latent = method.embedding.latent[: method.demo_weights.shape[0]]
    z = proposal.point[: method.options["latent_dim"]]
    return bool(((z >= latent.min(0).values - 1e-9) & (z <= latent.max(0).values + 1e-9)).all())


@pytest.mark.parametrize("explore", ["none", "residual"])
def test_proposals_leave_the_demos_latent_box_only_when_exploring(setting, explore):
    task, data = setting
    options = {**SMALL, "explore": explore, "refit_every": 4}
    method = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=1, n_seed=4, **options)
    outside = []
    for _ in range(12):
        [p] = method.ask()
        off_box = not _in_demo_box(method, p)
        off_manifold = p.point.shape[0] > 2 and bool(p.point[2:].abs().max() > 1e-9)
        outside.append(off_box or off_manifold)
        method.tell([p], [reward_of(task, data, p.weights)])
    assert any(outside) == (explore != "none")
    assert p.point.shape == ((2,) if explore == "none" else (4,))


def test_trust_region_shrinks_on_failures(setting):
    task, data = setting
    method = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=0, n_seed=4, failure_tolerance=1,
                         **SMALL)
    drive(method, task, data, 4)
    [p] = method.ask()
    method.tell([p], [-10.0])  # worse than the incumbent: a failure, tau_fail = 1 halves the region
    assert method.region.length == pytest.approx(0.4)
    box = method._search_box()
    assert (box[1] - box[0] < method.box[1] - method.box[0] + 1e-12).all()


def test_state_dict_round_trip_continues_exactly(setting):
    task, data = setting
    kwargs = dict(seed=2, n_seed=4, **SMALL)
    whole = make_method("mi-gplvm-adaptive", data.weights, data.rewards, **kwargs)
    reference = drive(whole, task, data, 10, batch=2)
    first = make_method("mi-gplvm-adaptive", data.weights, data.rewards, **kwargs)
    half = drive(first, task, data, 4, batch=2) + first.ask(2)  # two pending proposals travel with the state
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    second = make_method("mi-gplvm-adaptive", data.weights, data.rewards, **kwargs)
    second.load_state_dict(torch.load(buffer, weights_only=True))
    pending = [second.pending[p.id] for p in half[4:]]
    second.tell(pending, [reward_of(task, data, p.weights) for p in pending])
    rest = drive(second, task, data, 4, batch=2)
    for a, b in zip(reference, half + rest, strict=True):
        assert a.id == b.id and torch.equal(a.weights, b.weights) and torch.equal(a.point, b.point)


SCRIPT = """
import hashlib, json
from torchlatent import make_method
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask
task = PointReachTask()
data = DemoSet.from_task(task, task.demonstrations(16, n_steps=40, seed=0), n_basis=5)
m = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=5, n_seed=4, latent_dim=2, refit_every=3,
                refit_iter=10, explore="residual", residual_dim=2)
out = []
for _ in range(8):
    [p] = m.ask()
    m.tell([p], [task.rollout(data.promp.trajectory(p.weights, data.n_steps)).reward])
    out.append(p.weights.tolist())
print(hashlib.sha256(json.dumps(out).encode()).hexdigest())
"""


def test_same_seed_same_proposals_across_processes():
    digests = {subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True).stdout
               for _ in range(2)}
    assert len(digests) == 1


def test_options_are_checked():
    W, R = torch.randn(10, 6, dtype=torch.float64), torch.randn(10, dtype=torch.float64)
    for options, name in [({"explore": "nowhere"}, "explore"), ({"rank_k": 0.0}, "rank_k"),
                          ({"refit_every": -1}, "refit_every"), ({"gplvm": "exact"}, "gplvm"),
                          ({"box_margin": -0.1}, "box_margin")]:
        with pytest.raises(ValueError, match=name):
            make_method("mi-gplvm-adaptive", W, R, n_seed=4, latent_dim=2, **options)


def test_trust_region_rules():
    region = TrustRegion(dim=6)
    assert region.failure_tolerance == 6 and region.length == 0.8
    for _ in range(3):
        region.update(-1.0, torch.tensor([-0.5]))
    assert region.length == 1.6  # doubled after tau_succ = 3 successes
    for _ in range(3):
        region.update(-0.1, torch.tensor([-0.05]))
    assert region.length == 1.6  # at most L_max
    region.update(-0.1, torch.tensor([-0.09999999]))  # below the 1e-3 relative margin: a failure
    for _ in range(5):
        region.update(-0.1, torch.tensor([-0.2]))
    assert region.length == 0.8 and region.n_failure == 0
    while not region.expired:
        for _ in range(6):
            region.update(-0.1, torch.tensor([-0.2]))
    assert region.length < 0.5**7
    region.restart()
    assert region.length == 0.8 and region.n_restarts == 1
    region.length = 0.1
    box = region.box(torch.full((6,), 0.5, dtype=torch.float64),
                     torch.tensor([1.0, 2, 4, 1, 1, 1], dtype=torch.float64))
    sides = box[1] - box[0]
    assert torch.allclose(sides.log().sum().exp(), torch.tensor(0.1**6, dtype=torch.float64))  # volume L^d
    assert sides[2] / sides[0] == pytest.approx(4.0)
    assert TrustRegion.from_state_dict(region.state_dict()).state_dict() == region.state_dict()


def test_gplvm_refit_with_point_weights_keeps_plain_fit(setting):
    _, data = setting
    plain = MIGPLVM(latent_dim=2).fit(data.weights, data.rewards)
    again = MIGPLVM(latent_dim=2).fit(data.weights, data.rewards)
    assert torch.equal(plain.latent, again.latent)
    weights = torch.linspace(0.1, 1.0, 16, dtype=torch.float64)
    again.refit(data.weights, data.rewards, plain.latent, weights, max_iter=5)
    assert torch.equal(again.gp.point_weights, weights)
    restored = MIGPLVM.from_state_dict(again.state_dict())
    assert torch.equal(restored.decode(plain.latent), again.decode(plain.latent))
    with pytest.raises(ValueError, match="point_weights"):
        again.refit(data.weights, data.rewards, plain.latent, -weights)
    with pytest.raises(ValueError, match="X_init"):
        again.refit(data.weights, data.rewards, plain.latent[:3])


def test_bayesian_gplvm_fits_decodes_and_restores(setting):
    _, data = setting
    model = BayesianMIGPLVM(latent_dim=2, max_iter=60).fit(data.weights, data.rewards)
    assert model.latent.shape == (16, 2)
    assert model.decode(model.latent).shape == (16, data.weights.shape[1])
    restored = BayesianMIGPLVM.from_state_dict(model.state_dict())
    assert torch.equal(restored.decode(model.latent), model.decode(model.latent))
    twice = BayesianMIGPLVM(latent_dim=2, max_iter=60).fit(data.weights, data.rewards)
    assert torch.equal(twice.latent, model.latent)
    model.refit(data.weights, data.rewards, model.latent, torch.ones(16, dtype=torch.float64), max_iter=5)
    assert model.project(data.weights[:2]).shape == (2, 2)


def test_runs_through_the_driver_into_a_run_directory(tmp_path):
    from torchlatent import optimize

    task = PointReachTask()
    demos = task.demonstrations(16, n_steps=40, seed=0)
    history = optimize(task, demos, method="mi-gplvm-adaptive", budget=3, n_seed=4, seed=0, directory=tmp_path / "run",
                       n_basis=5, progress=False, **SMALL)
    assert [r.phase for r in history.records] == ["seed"] * 4 + ["search"] * 3
    state = torch.load(tmp_path / "run" / "method_state.pt", weights_only=True)["method"]["method"]
    assert state["n_search"] == 3 and 0 <= state["n_on_face"] <= 3
