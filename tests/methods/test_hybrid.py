"""mi-gplvm-hybrid: the stall rule, the hand-over and the growing subspace, state, warm start, options."""

import io
import math
import subprocess
import sys

import pytest
import torch

from torchlatent import make_method, registry
from torchlatent.methods.hybrid import HybridMIGPLVM, seen_context_scale
from torchlatent.methods.warm_start import WarmStart
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask
from torchlatent.testing import drive, reward_of

# small fits: the tests check mechanisms, not how close a run gets
LATENT = {"latent_dim": 2, "refit_every": 3, "refit_iter": 10}
SMALL = {**LATENT, "full_fit_maxiter": 10}


@pytest.fixture(scope="module")
def setting():
    task = PointReachTask(target=(0.5, 0.0, -0.03))  # below every demo's lowest point
    data = DemoSet.from_task(PointReachTask(), PointReachTask().demonstrations(16, n_steps=40, seed=0), n_basis=5)
    return task, data


def build(data, seed=0, **options):
    return make_method("mi-gplvm-hybrid", data.weights, data.rewards, seed=seed, n_seed=4, **{**SMALL, **options})


def test_registered_with_the_adaptive_options_and_its_own():
    cls = registry()["mi-gplvm-hybrid"]
    assert cls is HybridMIGPLVM and set(registry()["mi-gplvm-adaptive"].OPTIONS) < set(cls.OPTIONS)
    assert cls.defaults()["design"] == "handover" and cls.defaults()["stall"] == 2
    assert cls.defaults()["full_search"] == "dfo" and cls.defaults()["full_dims"] == 6
    assert cls.defaults()["full_start"] == "plus" and cls.defaults()["full_basis"] == "random"
    assert cls.defaults()["seed_trials"] == "best" and cls.defaults()["warm_radius_init"] == 0.25
    assert cls.defaults()["allocation"] == "thompson"
    assert cls.defaults()["reward_transform"] == "auto" and cls.defaults()["full_fit_maxiter"] == 100
    assert cls.defaults()["full_kernel"] == "ard"
    assert cls.defaults()["full_prior"] == 0 and cls.defaults()["warm_full_prior"] == 10
    assert cls.supports_warm_start


def test_latent_stage_is_mi_gplvm_adaptive_until_the_stall(setting):
    """Before the first stall every proposal is the adaptive method's, bit for bit (with the
    adaptive method's random seed trials)."""
    task, data = setting
    hybrid = build(data, seed=3, design="handover", stall=1000, seed_trials="random")
    adaptive = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=3, n_seed=4, **LATENT)
    for a, b in zip(drive(hybrid, task, data, 9), drive(adaptive, task, data, 9), strict=True):
        assert torch.equal(a.weights, b.weights) and torch.equal(a.point, b.point)
    assert hybrid.stage == "latent" and hybrid.n_stalls == 0


def _in_demo_box(method, proposal) -> bool:
    latent = method.embedding.latent[: method.demo_weights.shape[0]]
    z = proposal.point[: method.options["latent_dim"]]
    return bool(((z >= latent.min(0).values - 1e-9) & (z <= latent.max(0).values + 1e-9)).all())


def _decoded(method, proposal) -> bool:
    """The proposal's weights are the decoded latent point (on the manifold)."""
    return torch.allclose(method.embedding.decode(proposal.point[None])[0], proposal.weights, atol=1e-9)


def test_proposals_leave_the_latent_box_only_after_the_hand_over(setting):
    task, data = setting
    method = build(data, seed=1, design="handover", stall=2, full_search="gp")
    stages = []
    for _ in range(16):
        [p] = method.ask()
        stage = method.stage
        if stage == "latent":  # on the decoded manifold, inside the latent box
            assert p.point.shape == (2,) and _in_demo_box(method, p) and _decoded(method, p)
        else:  # full weight space in demo units, inside the widened demo box
            assert p.point.shape == (data.weights.shape[1],)
            assert torch.allclose(method.full_mean + method.full_scale * p.point, p.weights)
            assert ((p.point >= method.full.bounds[0] - 1e-9) & (p.point <= method.full.bounds[1] + 1e-9)).all()
        stages.append(stage)
        method.tell([p], [reward_of(task, data, p.weights)])
    assert "full" in stages and stages == sorted(stages, key=["latent", "full"].index)
    assert method.full.train_X.shape[0] == method.obs_W.shape[0] == 16  # every observation kept


def test_stall_counts_search_batches_without_improvement(setting):
    task, data = setting
    method = build(data, seed=0, design="handover", stall=3)
    drive(method, task, data, 4)  # seed trials do not count
    assert method.n_stall == 0 and method.stage == "latent"
    for k in range(3):
        [p] = method.ask()
        method.tell([p], [-10.0])  # worse than every seed trial
        assert method.n_stall == (k + 1) % 3
    assert method.stage == "full" and method.n_stalls == 1
    [p] = method.ask()
    method.tell([p], [-1e-9])  # an improvement resets the count
    assert method.n_stall == 0


def test_grow_adds_residual_coordinates_at_each_stall(setting):
    task, data = setting
    D = data.weights.shape[1]
    method = build(data, seed=2, design="grow", stall=1, grow_dims=3)
    drive(method, task, data, 4)
    sizes = []
    for _ in range(6):
        [p] = method.ask()
        assert p.point.shape == (2 + method.n_residual,)
        method.tell([p], [-10.0])
        sizes.append(method.n_residual)
    assert sizes[:3] == [3, 9, min(D, 21)] and sizes[-1] == D and method.stage == "latent"
    V = method.directions
    assert torch.allclose(V.T @ V, torch.eye(D, dtype=V.dtype), atol=1e-9)  # the whole space, orthonormal
    assert method.surrogate.train_X.shape == (10, 2 + D)  # every observation carried into the new space


def test_portfolio_switches_arms_at_each_stall_and_both_keep_every_observation(setting):
    task, data = setting
    method = build(data, seed=1, design="portfolio", allocation="switch", stall=1, full_search="gp")
    drive(method, task, data, 4)
    stages = []
    for reward in [-10.0, -10.0, -10.0, -1e-9, -10.0]:
        [p] = method.ask()
        if method.stage == "latent":  # on the decoded manifold, inside the latent box
            assert p.point.shape == (2,) and _in_demo_box(method, p) and _decoded(method, p)
        else:  # the full arm: weights in demo units inside the widened demo box
            assert torch.allclose(method.full_mean + method.full_scale * p.point, p.weights)
            assert ((p.point >= method.full.bounds[0] - 1e-9) & (p.point <= method.full.bounds[1] + 1e-9)).all()
        stages.append(method.stage)
        method.tell([p], [reward])
    # a failure hands the next batch to the other arm; the improvement (-1e-9) keeps the full arm
    assert stages == ["latent", "full", "latent", "full", "full"] and method.n_stalls == 4 and method.stage == "latent"
    n = method.obs_W.shape[0]
    assert method.surrogate.train_X.shape[0] == method.full.train_X.shape[0] == n == 9


DESIGNS = {"handover": {"design": "handover"}, "grow": {"design": "grow"},
           "portfolio": {"design": "portfolio", "allocation": "switch"},
           "thompson": {"design": "portfolio", "allocation": "thompson"},
           "expand": {"design": "portfolio", "allocation": "switch", "full_expand": 1.0},
           "es": {"design": "handover", "full_search": "es"},
           "thompson-es": {"design": "portfolio", "allocation": "thompson", "full_search": "es"},
           "dfo": {"design": "handover", "full_search": "dfo", "full_dims": 3},
           "thompson-dfo": {"design": "portfolio", "allocation": "thompson", "full_search": "dfo", "full_dims": 3}}


def test_thompson_allocation_credits_each_arm_with_its_own_batches(setting):
    task, data = setting
    method = build(data, seed=2, design="portfolio", allocation="thompson", full_search="gp")
    drive(method, task, data, 4)
    assert method.arm_record.sum() == 0  # seed trials credit no arm
    arms = []
    for _ in range(8):
        [p] = method.ask()
        arms.append(method.stage)
        method.tell([p], [-10.0])  # a failure of the arm that proposed
    failures = method.arm_record[:, 1].tolist()
    assert failures == [arms.count("latent"), arms.count("full")] and method.arm_record[:, 0].sum() == 0
    assert method.n_stalls == 0  # Thompson sampling has no stall rule


@pytest.mark.parametrize("design", DESIGNS)
def test_state_round_trip_after_a_stall_continues_exactly(setting, design):
    task, data = setting
    kwargs = dict(seed=4, stall=2, seed_trials="random", **DESIGNS[design])  # random seeds: it stalls in 10
    reference = drive(build(data, **kwargs), task, data, 14, batch=2)
    first = build(data, **kwargs)
    head = drive(first, task, data, 10, batch=2) + first.ask(2)  # pending proposals travel with the state
    assert first.n_stalls >= 1 or first.full_started  # the state is taken after a hand-over / growth
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    second = build(data, **kwargs)
    second.load_state_dict(torch.load(buffer, weights_only=True))
    assert (second.stage, second.n_residual, second.n_stalls) == (first.stage, first.n_residual, first.n_stalls)
    pending = [second.pending[p.id] for p in head[10:]]
    second.tell(pending, [reward_of(task, data, p.weights) for p in pending])
    tail = drive(second, task, data, 2, batch=2)
    for a, b in zip(reference, head + tail, strict=True):
        assert a.id == b.id and torch.equal(a.weights, b.weights) and torch.equal(a.point, b.point)


SCRIPT = """
import hashlib, json
from torchlatent import make_method
from torchlatent.primitives.demos import DemoSet
from torchlatent.tasks import PointReachTask
task = PointReachTask(target=(0.5, 0.0, -0.03))
data = DemoSet.from_task(PointReachTask(), PointReachTask().demonstrations(16, n_steps=40, seed=0), n_basis=5)
m = make_method("mi-gplvm-hybrid", data.weights, data.rewards, seed=5, n_seed=4, stall=2, **OPTIONS)
out = []
for _ in range(12):
    [p] = m.ask()
    m.tell([p], [task.rollout(data.promp.trajectory(p.weights, data.n_steps)).reward])
    out.append(p.weights.tolist())
print(m.n_stalls + m.full_started, hashlib.sha256(json.dumps(out).encode()).hexdigest())
"""


@pytest.mark.parametrize("design", DESIGNS)
def test_same_seed_same_proposals_across_processes(design):
    script = SCRIPT.replace("OPTIONS", repr({**SMALL, **DESIGNS[design]}))
    outputs = {subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
               for _ in range(2)}
    assert len(outputs) == 1 and int(outputs.pop().split()[0]) >= 1


def test_the_full_domain_grows_only_at_the_faces_the_incumbent_lies_on(setting):
    task, data = setting
    method = build(data, seed=1, design="handover", stall=1, full_expand=0.5, full_search="gp")
    drive(method, task, data, 5)
    method._start_full()
    low, high = method.full.bounds.clone()
    demos = method.full_points(method.demo_weights)
    width = demos.max(0).values - demos.min(0).values
    u = (low + high) / 2
    u[0], u[2] = high[0], low[2] - 0.1 * width[2]  # on the top face of 0, beyond the bottom face of 2
    method.obs_W = torch.cat([method.obs_W, (method.full_mean + method.full_scale * u)[None]])
    method.obs_R = torch.cat([method.obs_R, method.obs_R.max()[None] + 1.0])  # the new incumbent
    method._expand_full()
    new_low, new_high = method.full.bounds
    assert torch.allclose(new_high[0], high[0] + 0.5 * width[0]) and torch.allclose(new_low[2], low[2] - 0.5 * width[2])
    unchanged = torch.ones_like(low, dtype=torch.bool)
    unchanged[[0, 2]] = False
    assert torch.equal(new_low[unchanged], low[unchanged]) and torch.equal(new_high[unchanged], high[unchanged])
    assert torch.equal(new_low[0], low[0]) and torch.equal(new_high[2], high[2])
    assert method.n_expansions == 1 and method.full.model is None  # refitted on the larger box
    method._expand_full()  # the incumbent is inside now: nothing moves
    assert method.n_expansions == 1


def test_full_proposals_leave_the_demo_box_only_with_full_expand(setting):
    task, data = setting
    outside = {}
    for expand in (0.0, 1.0):
        method = build(data, seed=1, design="handover", stall=1, full_expand=expand, full_search="gp")
        drive(method, task, data, 6)
        if method.full is None:
            method._start_full()
        first = method.full.bounds.clone()
        leaving = 0
        for _ in range(14):
            [p] = method.ask()
            if method.stage == "full":
                assert ((p.point >= method.full.bounds[0] - 1e-9) & (p.point <= method.full.bounds[1] + 1e-9)).all()
                leaving += int(((p.point < first[0] - 1e-9) | (p.point > first[1] + 1e-9)).any())
            method.tell([p], [reward_of(task, data, p.weights)])
        outside[expand] = (leaving, method.n_expansions)
    assert outside[0.0] == (0, 0) and outside[1.0][0] >= 1 and outside[1.0][1] >= 1


def _arms_after_failures(method, task, data, n=6) -> list[str]:
    drive(method, task, data, 4)
    arms = []
    for _ in range(n):
        [p] = method.ask()
        arms.append(method.stage)
        method.tell([p], [-10.0])
    return arms


def test_full_prior_lets_the_latent_arm_propose_first(setting):
    task, data = setting
    arms = {prior: _arms_after_failures(build(data, seed=2, design="portfolio", allocation="thompson",
                                              full_prior=prior), task, data) for prior in (0, 1000)}
    assert "full" in arms[0] and arms[1000] == ["latent"] * 6


@pytest.mark.parametrize("warm", [False, True])
def test_warm_full_prior_replaces_full_prior_only_when_warm_started(setting, warm):
    task, data = setting
    arms = {}
    for full_prior, warm_full_prior in ((0, 1000), (1000, 0)):
        method = build(data, seed=2, design="portfolio", full_prior=full_prior, warm_full_prior=warm_full_prior)
        if warm:
            method.warm_start(_earlier(data, task))
        arms[full_prior] = _arms_after_failures(method, task, data)
    never, even = (0, 1000) if warm else (1000, 0)  # keyed by full_prior
    assert arms[never] == ["latent"] * 6 and "full" in arms[even]


def test_es_full_arm_steps_around_the_incumbent_by_the_one_fifth_rule_and_leaves_the_box(setting):
    task, data = setting
    method = build(data, seed=1, design="handover", stall=1, full_search="es", full_step_init=2.0)
    steps, leaving = [], 0
    for _ in range(16):
        [p] = method.ask()
        full = method.stage == "full"
        if full:
            incumbent = method.full_points(method.obs_W[method.obs_R.argmax()][None])[0]
            sigma = method.full_step.sigma
            draw = torch.randn(incumbent.shape[0], dtype=incumbent.dtype,
                               generator=torch.Generator().manual_seed(method.seed * 1_000_003 + p.id))
            assert torch.allclose(p.point, incumbent + sigma * draw)
            low, high = method._demo_box()
            leaving += int(((p.point < low) | (p.point > high)).any())
            before = float(method.obs_R.max())
        reward = reward_of(task, data, p.weights)
        method.tell([p], [reward])
        if full:
            steps.append((sigma, method.full_step.sigma, reward > before + 1e-3 * abs(before)))
    assert method.full is None and steps and leaving >= 1  # no surrogate; not caged by the demos' box
    for sigma, after, success in steps:
        assert math.isclose(after, sigma * math.exp(0.8 if success else -0.2)) or after == 2.0  # or a restart


def test_dfo_full_arm_searches_a_subspace_through_the_incumbent_and_leaves_the_box(setting):
    task, data = setting
    method = build(data, seed=1, design="handover", stall=1, full_search="dfo", full_dims=3, full_radius_init=2.0)
    kinds, leaving = [], 0
    for _ in range(20):
        [p] = method.ask()
        if method.stage == "full":
            search = method.full_dfo
            expected, kind = search.ask()
            assert torch.allclose(p.point, expected) and method.full_kinds[p.id] == (kind, True, 0)
            offset = p.point - search.origin
            assert torch.allclose(search.basis @ (search.basis.T @ offset), offset)  # inside its subspace
            low, high = method._demo_box()
            leaving += int(((p.point < low) | (p.point > high)).any())
            kinds.append(kind)
        method.tell([p], [reward_of(task, data, p.weights)])
    assert method.full is None and kinds[:4] == ["start"] * 3 + ["step"] and leaving >= 1
    assert method.n_full_restarts == 0 and method.full_dfo.S.shape[0] == 1 + len(kinds)  # every rollout told


def _dfo_handed_over(data, task):
    method = _handed_over(data, task, None, seed=1, full_dims=3)
    assert method.stage == "full" and method.full_dfo is not None
    return method


@pytest.mark.parametrize("basis", ["random", "demos"])
def test_dfo_basis_demos_holds_the_demos_principal_directions(setting, basis):
    task, data = setting
    method = _handed_over(data, task, None, seed=1, full_dims=4, full_basis=basis)
    V = method.full_dfo.basis  # (D, 4) in demo units
    U = method.full_points(data.weights)
    principal = torch.linalg.svd(U - U.mean(0), full_matrices=False)[2][:2].T  # latent_dim = 2
    inside = torch.allclose(V @ (V.T @ principal), principal, atol=1e-9)
    assert inside == (basis == "demos") and torch.allclose(V.T @ V, torch.eye(4, dtype=V.dtype), atol=1e-12)


@pytest.mark.parametrize("trials", ["random", "best"])
def test_seed_trials_are_the_demos_of_highest_reward_or_the_adaptive_methods_draw(setting, trials):
    task, data = setting
    method = build(data, seed=3, seed_trials=trials)
    best = torch.argsort(data.rewards, descending=True)[:4]  # n_seed = 4
    asked = method.ask(4)
    assert [p.phase for p in asked] == ["seed"] * 4
    drawn = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=3, n_seed=4, **LATENT).seed_queue
    expected = best if trials == "best" else drawn
    assert not torch.equal(best, drawn)
    for p, index in zip(asked, expected.tolist()):
        assert torch.allclose(p.weights, method.embedding.decode(method.embedding.latent[index]))


def test_seed_trials_best_breaks_ties_in_an_order_drawn_with_the_seed():
    W = torch.randn(12, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    R = torch.tensor([-1.0] * 4 + [-2.0] * 8, dtype=torch.float64)  # four demos tie for the best
    queues = [make_method("mi-gplvm-hybrid", W, R, seed=s, n_seed=3, latent_dim=2).seed_queue for s in range(6)]
    assert all(set(q.tolist()) <= {0, 1, 2, 3} for q in queues)
    assert len({tuple(q.tolist()) for q in queues}) > 1
    again = make_method("mi-gplvm-hybrid", W, R, seed=2, n_seed=3, latent_dim=2).seed_queue
    assert torch.equal(again, queues[2])


def test_dfo_basis_contexts_holds_where_the_earlier_contexts_best_weights_differ(setting):
    task, data = setting
    earlier = _earlier(data, task)  # two contexts, alternating
    bests = [earlier.weights[i::2][earlier.rewards[i::2].argmax()] for i in (0, 1)]
    for basis in ("contexts", "random"):
        method = _handed_over(data, task, earlier, seed=1, full_dims=4, full_basis=basis)
        assert method.stage == "full"
        d = method.full_points(bests[0][None])[0] - method.full_points(bests[1][None])[0]
        V = method.full_dfo.basis
        assert torch.allclose(V @ (V.T @ d), d, atol=1e-9) == (basis == "contexts")
    scratch, random = (_handed_over(data, task, None, seed=1, full_dims=4, full_basis=b)
                       for b in ("contexts", "random"))
    assert torch.equal(scratch.full_dfo.basis, random.full_dfo.basis)  # from scratch there are no contexts


def test_warm_radius_init_is_the_first_radius_of_a_warm_started_subspace_search(setting):
    task, data = setting
    for earlier, expected in ((None, 0.7), (_earlier(data, task), 0.2)):
        method = _handed_over(data, task, earlier, seed=1, full_radius_init=0.7, warm_radius_init=0.2)
        assert method.stage == "full" and method.full_dfo.radius == expected


@pytest.mark.parametrize("start, n_start", [("both", 8), ("plus", 4)])
def test_dfo_full_start_sets_the_start_points(setting, start, n_start):
    task, data = setting
    method = _handed_over(data, task, None, seed=1, full_dims=4, full_start=start)
    assert len(method.full_dfo.queue) == n_start


def test_dfo_plans_one_point_at_a_time_whatever_is_pending_or_told_first(setting):
    task, data = setting
    method = _dfo_handed_over(data, task)
    [p1], [p2] = method.ask(), method.ask()
    assert method.full_kinds[p1.id][1] and not method.full_kinds[p2.id][1]  # one planned point pending
    method.tell([p2], [reward_of(task, data, p2.weights)])
    [p3] = method.ask()
    assert not method.full_kinds[p3.id][1] and len(method.full_dfo.queue) == 3  # p1 still pending
    method.tell([p1], [reward_of(task, data, p1.weights)])
    [p4] = method.ask()
    assert method.full_kinds[p4.id][1] and len(method.full_dfo.queue) == 2  # p1 used a start point


def test_dfo_restart_ignores_the_earlier_subspaces_pending_points(setting):
    task, data = setting
    method = _dfo_handed_over(data, task)
    [p1], [p2] = method.ask(), method.ask()
    method.full_dfo.radius_min = 1e9  # the next tell collapses the radius
    method.tell([p1], [reward_of(task, data, p1.weights)])
    assert method.n_full_restarts == 1 and method.full_dfo.S.shape[0] == 1
    method.tell([p2], [reward_of(task, data, p2.weights)])
    assert method.full_dfo.S.shape[0] == 1  # p2 lies in the earlier subspace, not in this one


def test_dfo_start_points_fail_without_counting_against_the_full_arm(setting):
    task, data = setting
    method = build(data, seed=2, design="portfolio", allocation="thompson", full_search="dfo", full_dims=3)
    counted = []
    for _ in range(16):
        [p] = method.ask()
        record = method.arm_record.clone()
        kind = method.full_kinds.get(p.id, (None,))[0]
        method.tell([p], [reward_of(task, data, p.weights)])
        if kind is not None:
            change = method.arm_record[1] - record[1]
            counted.append((kind, int(change.sum()), int(change[0])))
    assert counted, "the full arm was never drawn"
    for kind, changed, success in counted:
        assert changed == (1 if kind == "step" or success else 0)


def test_options_are_checked():
    W, R = torch.randn(10, 6, dtype=torch.float64), torch.randn(10, dtype=torch.float64)
    for options, name in [({"design": "bandit"}, "design"), ({"allocation": "ucb"}, "allocation"),
                          ({"full_refit_every": 0}, "full_refit_every"), ({"stall": 0}, "stall"),
                          ({"full_margin": -0.1}, "full_margin"), ({"full_expand": -1.0}, "full_expand"),
                          ({"full_prior": -1}, "full_prior"), ({"full_fit_maxiter": -1}, "full_fit_maxiter"),
                          ({"warm_full_prior": -1}, "warm_full_prior"), ({"full_kernel": "rq"}, "full_kernel"),
                          ({"full_length_init": 2.0}, "full_length_init"),
                          ({"full_failure_tolerance": 0}, "full_failure_tolerance"), ({"grow_dims": 0}, "grow_dims"),
                          ({"context_prior": "fixed"}, "context_prior"), ({"stall": 2.5}, "stall"),
                          ({"reward_transform": "sqrt"}, "reward_transform"),
                          ({"design": "grow", "explore": "residual"}, "explore"), ({"rank_k": 0.0}, "rank_k"),
                          ({"full_search": "cmaes"}, "full_search"),
                          ({"full_step_init": 0.0}, "full_step_init"), ({"full_dims": 0}, "full_dims"),
                          ({"full_radius_init": 0.0}, "full_radius_init"), ({"full_basis": "pca"}, "full_basis"),
                          ({"full_start": "minus"}, "full_start"),
                          ({"seed_trials": "worst"}, "seed_trials"), ({"warm_radius_init": 0.0}, "warm_radius_init")]:
        with pytest.raises(ValueError, match=name):
            make_method("mi-gplvm-hybrid", W, R, n_seed=4, latent_dim=2, **options)


@pytest.mark.parametrize("maxiter, expected", [(0, None), (7, 7)])
def test_full_fit_maxiter_reaches_the_full_arm_from_scratch_and_warm_started(setting, maxiter, expected):
    task, data = setting
    for earlier in (None, _earlier(data, task)):
        method = _handed_over(data, task, earlier, full_search="gp", full_fit_maxiter=maxiter)
        assert method.stage == "full" and method.full.fit_maxiter == expected


def _handed_over(data, task, earlier, **options):
    """A hand-over run (warm-started from ``earlier`` unless None), stopped at the hand-over
    (at most 10 executions in), before the full arm's first fit."""
    method = build(data, design="handover", stall=1, **options)
    if earlier is not None:
        method.warm_start(earlier)
    for _ in range(10):
        if method.stage == "full":
            break
        drive(method, task, data, 1)
    return method


@pytest.mark.parametrize("kernel", ["ard", "subspace"])
def test_full_kernel_subspace_gives_the_full_arm_the_demos_principal_directions(setting, kernel):
    task, data = setting
    for earlier in (None, _earlier(data, task)):
        method = _handed_over(data, task, earlier, full_search="gp", full_kernel=kernel)
        assert method.stage == "full"
        if kernel == "ard":
            assert method.full.subspace is None
            continue
        V = method.full.subspace  # (D, latent_dim), principal directions over the demos' spread
        U = method.full_points(data.weights)
        _, _, Vh = torch.linalg.svd(U - U.mean(0), full_matrices=False)
        spread = (U @ V).max(0).values - (U @ V).min(0).values
        assert V.shape == (data.weights.shape[1], 2) and torch.allclose(spread, torch.ones(2, dtype=V.dtype))
        assert torch.allclose((V / V.norm(dim=0)).T.abs(), Vh[:2].abs())


def test_options_stored_before_they_existed_take_the_values_the_run_began_with():
    cls = registry()["mi-gplvm-hybrid"]
    new = ("full_fit_maxiter", "warm_full_prior", "full_kernel", "full_search", "full_start", "full_basis",
           "seed_trials", "warm_radius_init")
    old = {k: v for k, v in cls.defaults().items() if k not in new}
    assert cls.stored_options({**old, "full_prior": 3}) == {**old, "full_prior": 3, "full_fit_maxiter": 0,
                                                            "warm_full_prior": 3, "full_kernel": "ard",
                                                            "full_search": "gp", "full_start": "both",
                                                            "full_basis": "random", "seed_trials": "random",
                                                            "warm_radius_init": old["full_radius_init"]}
    assert cls.stored_options({**old, "full_radius_init": 0.4})["warm_radius_init"] == 0.4
    assert cls.stored_options(cls.defaults()) == cls.defaults()


def test_seen_context_scale_puts_the_prior_mode_at_the_farthest_context():
    contexts = torch.tensor([[0.55, 0.085, 0.02], [0.52, 0.033, 0.02]], dtype=torch.float64)
    new = torch.tensor([0.57, 0.06, 0.02], dtype=torch.float64)
    fallback = torch.full((3,), 0.05, dtype=torch.float64)
    scale = seen_context_scale(contexts, new, fallback)
    d_max = (contexts - new).norm(dim=-1).max()
    assert torch.allclose(scale * torch.exp(torch.tensor(-1.0, dtype=torch.float64)), d_max.expand(3))
    assert torch.equal(seen_context_scale(new[None], new, fallback), fallback)


def _earlier(data, task, n=6):
    g = torch.Generator().manual_seed(0)
    W = data.weights[:n] + 0.01 * torch.randn(n, data.weights.shape[1], dtype=torch.float64, generator=g)
    R = torch.tensor([reward_of(task, data, w) for w in W], dtype=torch.float64)
    contexts = torch.tensor([[0.0, 0.02], [0.03, 0.0]], dtype=torch.float64).repeat(n // 2, 1)
    return WarmStart(W, R, contexts, torch.zeros(2, dtype=torch.float64), torch.full((2,), 0.05, dtype=torch.float64),
                     torch.empty(0, data.weights.shape[1], dtype=torch.float64))


@pytest.mark.parametrize("prior, design", [("seen", "handover"), ("task", "handover"), ("seen", "portfolio")])
def test_warm_start_uses_earlier_runs_through_the_hand_over(setting, prior, design):
    task, data = setting
    earlier = _earlier(data, task)
    method = build(data, seed=0, stall=1, context_prior=prior, design=design, full_search="gp")
    method.warm_start(earlier)
    expected = torch.full((2,), 2.718281828459045 * 0.03) if prior == "seen" else earlier.context_scale
    assert torch.allclose(method.earlier.context_scale, expected.to(torch.float64))
    assert method.surrogate.train_X.shape[0] == 6
    drive(method, task, data, 10)
    if method.stage == "full":  # earlier rollouts enter the full-space surrogate at their contexts
        assert method.full.train_C.shape[0] == 6 + method.obs_W.shape[0]
    assert method.n_stalls >= 1 if design == "handover" else method.arm_record.sum() >= 1


def test_warm_started_default_hands_over_to_the_subspace_search_at_the_runs_incumbent(setting):
    task, data = setting
    method = _handed_over(data, task, _earlier(data, task), seed=0)
    assert method.stage == "full" and method.full is None and method.n_full_restarts == 0
    best = method.full_points(method.obs_W[method.obs_R.argmax()][None])[0]
    assert torch.allclose(method.full_dfo.origin, best) and float(method.full_dfo.R[0]) == float(method.obs_R.max())


@pytest.mark.parametrize("chosen, scratch, warm", [("auto", "log", "none"), ("log", "log", "log"),
                                                   ("none", "none", "none")])
def test_reward_transform_auto_is_log_from_scratch_and_raw_when_warm_started(setting, chosen, scratch, warm):
    task, data = setting
    earlier = _earlier(data, task)
    cold, hot = (build(data, seed=0, stall=1, reward_transform=chosen, full_search="gp") for _ in range(2))
    hot.warm_start(earlier)
    assert (cold.reward_transform(), hot.reward_transform()) == (scratch, warm)
    R = earlier.rewards
    assert torch.equal(hot.surrogate.train_R, R if warm == "none" else -torch.log(-R))
    drive(hot, task, data, 6, batch=2)  # both arms' surrogates model the same target
    if hot.full is not None:
        assert torch.equal(hot.full.train_R[-hot.obs_R.shape[0]:], hot.target(hot.obs_R))
    assert torch.equal(cold.target(R), R if scratch == "none" else -torch.log(-R))


def test_reward_transform_auto_needs_negative_rewards_from_scratch(setting):
    method = build(setting[1])
    with pytest.raises(ValueError, match="option 'reward_transform' = 'auto' takes the log of negative rewards"):
        method.target(torch.tensor([-1.0, 0.5], dtype=torch.float64))


def test_zero_earlier_runs_change_nothing(setting):
    task, data = setting
    empty = WarmStart(torch.empty(0, data.weights.shape[1], dtype=torch.float64), torch.empty(0, dtype=torch.float64),
                      torch.empty(0, 2, dtype=torch.float64), torch.zeros(2, dtype=torch.float64),
                      torch.ones(2, dtype=torch.float64), torch.empty(0, data.weights.shape[1], dtype=torch.float64))
    plain, warm = build(data, seed=1, stall=2), build(data, seed=1, stall=2)
    warm.warm_start(empty)
    for a, b in zip(drive(plain, task, data, 9), drive(warm, task, data, 9), strict=True):
        assert torch.equal(a.weights, b.weights)


def test_optimize_runs_it_on_via_point_demos(tmp_path):
    from torchlatent import optimize
    from torchlatent.tasks import ViaPointTask

    task = ViaPointTask(shape="loop", n_demos=9, demo_seed=13, via_offset=0.006)
    history = optimize(task, task.demonstrations(), method="mi-gplvm-hybrid", budget=8, n_seed=3, seed=0,
                       directory=tmp_path / "run", n_basis=6, progress=False, latent_dim=2, stall=2)
    assert [r.phase for r in history.records] == ["seed"] * 3 + ["search"] * 8
    assert all(0 <= r.info["distance_m"] < 0.1 for r in history.records)
    assert (tmp_path / "run" / "method_state.pt").is_file()


@pytest.mark.parametrize("space", ["cartesian-3d", "joint"])
def test_optimize_runs_it_on_3d_and_joint_space_demos(space):
    from torchlatent import optimize
    from torchlatent.tasks import FeedingTask

    if space == "joint":
        task = FeedingTask(space="joint")
        demos, D = task.load_demonstrations()[:12].double(), 7 * 6
    else:
        task, demos, D = PointReachTask(target=(0.5, 0.0, -0.03)), PointReachTask().demonstrations(12, seed=1), 3 * 6
    history = optimize(task, demos, method="mi-gplvm-hybrid", budget=4, n_seed=3, seed=0, n_basis=6, progress=False,
                       latent_dim=2, allocation="switch", stall=1)  # the full arm proposes after a failed batch
    assert [r.phase for r in history.records] == ["seed"] * 3 + ["search"] * 4
    assert all(r.weights.shape == (D,) and math.isfinite(r.reward) for r in history.records)
    assert any(r.point.shape == (D,) for r in history.records)  # a full-arm proposal, in demo units
