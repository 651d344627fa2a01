"""Contexts recorded with every trial, warm start from earlier runs, the via-point hint."""

import csv
import io
import json

import pytest
import torch

from torchlatent import BayesianOptimizer, Study, make_method, optimize
from torchlatent.bo import ContextualOptimizer, optimizer_from_state_dict
from torchlatent.cli.config import ConfigError, load_config
from torchlatent.methods import warm_start_methods
from torchlatent.primitives.demos import DemoSet
from torchlatent.study.earlier_runs import read_earlier_runs
from torchlatent.tasks import PointReachTask

F64 = torch.float64
SMALL = {"n_seed": 3, "n_basis": 5, "latent_dim": 2, "progress": False}
ADAPTIVE = {"refit_every": 3, "refit_iter": 10}  # refits within a few tells


class ContextReach(PointReachTask):
    """PointReachTask whose context is its target (metres), sharing over 5 cm."""

    context_scale = 0.05

    @property
    def context(self):
        return self.target.clone()

    def via_points(self, demos):
        return torch.tensor([0.5], dtype=F64), self.target[None]


@pytest.fixture(scope="module")
def demos():
    return PointReachTask().demonstrations(14, n_steps=40, seed=0)


def rows_of(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def entries_of(path):
    return [json.loads(line) for line in open(path)]


def records(history):
    return [(r.phase, r.weights, r.reward) for r in history.records]


def same(a, b):
    return len(a) == len(b) and all(pa == pb and torch.equal(wa, wb) and ra == rb
                                    for (pa, wa, ra), (pb, wb, rb) in zip(a, b))


def test_contexts_are_recorded_and_reloaded(tmp_path, demos):
    task = ContextReach(target=(0.5, 0.02, 0.0))
    optimize(task, demos, budget=2, seed=0, directory=tmp_path / "run", **SMALL)
    rows = rows_of(tmp_path / "run" / "history.csv")
    assert list(rows[0])[-6:] == ["context_0", "context_1", "context_2", "wall_time_s", "error", "state"]
    assert all([float(r[f"context_{i}"]) for i in range(3)] == [0.5, 0.02, 0.0] for r in rows)
    assert all(e["context"] == [0.5, 0.02, 0.0] for e in entries_of(tmp_path / "run" / "rollouts.jsonl"))
    study = Study.load(tmp_path / "run")
    assert study.context.tolist() == [0.5, 0.02, 0.0]
    assert all(t.context.tolist() == [0.5, 0.02, 0.0] for t in study.trials) and study.n_finished == 5
    # a task without a context keeps today's columns and entries
    optimize(PointReachTask(), demos, budget=1, seed=0, directory=tmp_path / "plain", **SMALL)
    assert "context_0" not in rows_of(tmp_path / "plain" / "history.csv")[0]
    assert "context" not in entries_of(tmp_path / "plain" / "rollouts.jsonl")[0]


def test_zero_earlier_runs_is_no_warm_start_bit_for_bit(tmp_path, demos):
    task = ContextReach(target=(0.5, 0.0, 0.0))
    plain = optimize(task, demos, budget=4, seed=1, **SMALL)
    assert same(records(optimize(task, demos, budget=4, seed=1, warm_start=[], **SMALL)), records(plain))
    Study.create(tmp_path / "empty", demos, [task.reward(d) for d in demos], n_seed=3, n_basis=5, latent_dim=2,
                 context=task.context)  # a study with no finished trial
    warm = optimize(task, demos, budget=4, seed=1, warm_start=[tmp_path / "empty"], **SMALL)
    assert same(records(warm), records(plain))


def earlier_run(path, target, demos, seed=0, budget=8, **options):
    return optimize(ContextReach(target=target), demos, budget=budget, seed=seed, directory=path,
                    **{**SMALL, **options})


def test_incompatible_runs_and_methods_are_refused(tmp_path, demos):
    task = ContextReach(target=(0.5, 0.0, 0.0))
    earlier_run(tmp_path / "basis7", (0.52, 0.0, 0.0), demos, budget=1, n_basis=7)
    with pytest.raises(ValueError, match="3 DoF x 7 basis functions, this run 3 x 5: runs of another robot"):
        optimize(task, demos, budget=1, warm_start=[tmp_path / "basis7"], **SMALL)
    optimize(PointReachTask(), demos, budget=1, directory=tmp_path / "plain", **SMALL)
    with pytest.raises(ValueError, match="recorded no context"):
        optimize(task, demos, budget=1, warm_start=[tmp_path / "plain"], **SMALL)
    with pytest.raises(ValueError, match="holds no study"):
        optimize(task, demos, budget=1, warm_start=[tmp_path / "nothing"], **SMALL)
    with pytest.raises(ValueError, match="warm_start needs the study's context"):
        optimize(PointReachTask(), demos, budget=1, warm_start=[tmp_path / "basis7"], **SMALL)
    with pytest.raises(ValueError, match="lists the run's own directory"):
        optimize(task, demos, budget=1, directory=tmp_path / "self", warm_start=[tmp_path / "self"], **SMALL)
    for method in ("mi-gplvm", "mi-gplvm-adaptive", "mi-gplvm-hybrid"):
        with pytest.raises(ValueError, match="batch_acquisition='pure-exploration' does not combine with a warm"):
            optimize(task, demos, method, budget=1, warm_start=[tmp_path / "basis7"], n_basis=7,
                     batch_acquisition="pure-exploration", **{k: v for k, v in SMALL.items() if k != "n_basis"})
    assert warm_start_methods() == ["gplvm", "mi-gplvm", "mi-gplvm-adaptive", "mi-gplvm-hybrid"]
    with pytest.raises(ValueError, match="method 'reps' cannot use warm_start .*: gplvm, mi-gplvm, mi-gplvm-adapt"):
        optimize(task, demos, "reps", budget=1, n_seed=3, n_basis=5, progress=False, via_point_hint=True)
    with pytest.raises(ValueError, match="offers no via-points"):
        optimize(PointReachTask(), demos, budget=1, via_point_hint=True, **SMALL)
    with pytest.raises(ConfigError, match="method 'cmaes' cannot be warm-started"):
        load_config("experiments/configs/feeding.yaml", ["method.name=cmaes", "warm_start=[runs/a]"])


def test_the_hint_is_the_conditioned_promp_and_comes_first(demos):
    task = ContextReach(target=(0.52, 0.03, 0.0))
    history = optimize(task, demos, budget=1, seed=0, via_point_hint=True, **SMALL)
    assert [r.phase for r in history.records] == ["hint", "seed", "seed", "seed"]
    promp = history.model.promp
    hint = promp.condition(torch.tensor([0.5], dtype=F64), task.target[None]).mu_w
    assert torch.equal(history.records[0].weights, hint)
    path = promp.trajectory(hint, 40)
    assert (path[[i for i in range(40) if abs(i / 39 - 0.5) < 0.02]] - task.target).norm(dim=-1).min() < 0.01


def test_near_runs_replace_the_seed_trials_and_a_resumed_run_continues_exactly(tmp_path, demos):
    for k, target in enumerate([(0.48, 0.0, 0.0), (0.52, 0.02, 0.0)]):
        earlier_run(tmp_path / f"early{k}", target, demos, seed=k)
    runs = [tmp_path / "early0", tmp_path / "early1"]
    task = ContextReach(target=(0.5, 0.01, 0.0))
    full = optimize(task, demos, budget=3, seed=2, warm_start=runs, **SMALL)
    assert [r.phase for r in full.records] == ["search"] * 6  # the earlier runs stand in for the seeds
    assert isinstance(full.surrogate, ContextualOptimizer) and full.surrogate.train_X.shape[0] == 2 * 11 + 6
    study = Study.create(tmp_path / "study", demos, [task.reward(d) for d in demos], n_seed=3, n_basis=5, seed=2,
                         latent_dim=2, context=task.context, context_scale=0.05, warm_start=runs)
    for k in range(6):
        study = Study.load(tmp_path / "study") if k == 3 else study  # another process takes over
        trial = study.ask()
        assert torch.equal(trial.weights, full.records[k].weights)
        study.tell(trial.number, task.rollout(trial.trajectory).reward)


def test_far_earlier_contexts_do_not_make_the_run_worse(tmp_path):
    """An earlier run 40 cm away (its own demos) has no say: the seed trials stay, the fitted
    context kernel gives the far rows ~0 weight and the run is not drawn toward the far target.

    The ends of the warm and the scratch run are compared within 1 cm: a run that trusted the far
    rows would end decimetres away, while two 10-execution runs on different surrogates part by
    a few mm (up to 4.3 mm on an AMD EPYC, 2 mm elsewhere)."""
    near, far = ContextReach(target=(0.5, 0.0, 0.0)), ContextReach(target=(0.9, 0.0, 0.0))
    optimize(far, far.demonstrations(14, n_steps=40, seed=5), budget=10, seed=5, directory=tmp_path / "far", **SMALL)
    demos = near.demonstrations(14, n_steps=40, seed=0)
    scratch = optimize(near, demos, budget=10, seed=0, **SMALL)
    warm = optimize(near, demos, budget=10, seed=0, warm_start=[tmp_path / "far"], **SMALL)
    assert [r.phase for r in warm.records][:3] == ["seed"] * 3
    relevance = float(torch.exp(-0.5 * ((0.4 / warm.surrogate.context_lengthscale()[0]) ** 2)))
    assert relevance < 1e-3
    best = lambda h: h.best().info["distance_m"]
    assert best(warm) <= best(scratch) + 0.01, (best(warm), best(scratch))


def test_contextual_optimizer_suggests_at_the_current_context_and_restores_exactly():
    g = torch.Generator().manual_seed(0)
    X, C = torch.rand(30, 2, generator=g, dtype=F64), torch.rand(30, 1, generator=g, dtype=F64)
    R = -((X - C) ** 2).sum(-1)  # best at x = (c, c): the optimum moves with the context
    bounds = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=F64)
    bo = ContextualOptimizer(bounds, context=[0.8], context_scale=0.5, seed=3)
    bo.observe(X, R, contexts=C)
    x = bo.suggest()
    assert x.shape == (1, 2) and (x - 0.8).abs().max() < 0.3
    other = ContextualOptimizer(bounds, context=[0.2], context_scale=0.5, seed=3)
    other.observe(X, R, contexts=C)
    assert (other.suggest() - 0.2).abs().max() < 0.3
    inside = bo.suggest(bounds=torch.tensor([[0.0, 0.0], [0.5, 0.5]], dtype=F64))
    assert (inside <= 0.5).all()
    again = optimizer_from_state_dict(bo.state_dict())
    assert isinstance(again, ContextualOptimizer) and torch.equal(again.suggest(), x)
    assert float(bo.relevance()) > 0.5
    with pytest.raises(ValueError, match=r"contexts must have shape \(2, 1\)"):
        bo.observe(X[:2], R[:2], contexts=torch.zeros(2, 3))


# ---------------------------------------------------------------------- mi-gplvm-adaptive
NEW = (0.5, 0.01, 0.0)  # the new context, 2-3 cm from the earlier ones


@pytest.fixture(scope="module")
def earlier_runs(tmp_path_factory, demos):
    """Two mi-gplvm runs (11 trials each) at contexts 2-3 cm from ``NEW``."""
    root = tmp_path_factory.mktemp("earlier")
    for k, target in enumerate([(0.48, 0.0, 0.0), (0.52, 0.02, 0.0)]):
        earlier_run(root / f"early{k}", target, demos, seed=k)
    return [root / "early0", root / "early1"]


def test_adaptive_zero_earlier_runs_is_no_warm_start_bit_for_bit(tmp_path, demos):
    task = ContextReach(target=NEW)
    run = lambda **kw: optimize(task, demos, "mi-gplvm-adaptive", budget=5, seed=1, **SMALL, **ADAPTIVE, **kw)
    plain = run()
    assert same(records(run(warm_start=[])), records(plain))
    Study.create(tmp_path / "empty", demos, [task.reward(d) for d in demos], n_seed=3, n_basis=5, latent_dim=2,
                 context=task.context)  # a study with no finished trial
    warm = run(warm_start=[tmp_path / "empty"], directory=tmp_path / "warm")
    assert same(records(warm), records(plain))
    assert type(Study.load(tmp_path / "warm", read_only=True).method.surrogate) is BayesianOptimizer


def test_adaptive_warm_start_from_near_runs(tmp_path, earlier_runs, demos):
    """Near earlier runs replace the seed trials, the hint comes first, and the surrogate models
    -log(-R) of the earlier rollouts at their contexts next to the run's own."""
    task = ContextReach(target=NEW)
    history = optimize(task, demos, "mi-gplvm-adaptive", budget=4, seed=2, warm_start=earlier_runs,
                       via_point_hint=True, directory=tmp_path / "warm", **SMALL, **ADAPTIVE)
    assert [r.phase for r in history.records] == ["hint"] + ["search"] * 6
    surrogate = Study.load(tmp_path / "warm", read_only=True).method.surrogate
    earlier = read_earlier_runs(earlier_runs, 5, 3, task.context)
    assert isinstance(surrogate, ContextualOptimizer) and surrogate.train_X.shape[0] == 2 * 11 + 7
    assert torch.equal(surrogate.train_C[:22], earlier.contexts)
    assert torch.equal(surrogate.train_R[:22], -torch.log(-earlier.rewards))
    own = torch.tensor([r.reward for r in history.records], dtype=F64)
    assert torch.equal(surrogate.train_R[22:], -torch.log(-own)) and (surrogate.train_C[22:] == task.context).all()


def adaptive(demos, earlier_runs, seed=0):
    """A warm-started mi-gplvm-adaptive (refit every 3 tells) on ``NEW``, its task and demo set."""
    task = ContextReach(target=NEW)
    data = DemoSet.from_task(task, demos, n_basis=5)
    method = make_method("mi-gplvm-adaptive", data.weights, data.rewards, seed=seed, n_seed=3, latent_dim=2,
                         **ADAPTIVE)
    earlier = read_earlier_runs(earlier_runs, 5, 3, task.context, context_scale=0.05)
    return method, earlier, task, data


def drive(method, task, data, n):
    seen = []
    for _ in range(n):
        [p] = method.ask()
        reward = task.rollout(data.promp.trajectory(p.weights, data.n_steps)).reward
        method.tell([p], [reward])
        seen.append((p.weights, reward))
    return seen


def test_adaptive_refit_carries_the_earlier_runs_into_the_new_space(earlier_runs, demos):
    method, earlier, task, data = adaptive(demos, earlier_runs)
    method.warm_start(earlier)
    M = earlier.n_rollouts
    assert method.seed_queue.numel() == 0 and method.surrogate.train_X.shape[0] == M
    before = method.surrogate.train_X.clone()
    drive(method, task, data, 3)  # the third tell refits the GPLVM
    assert method.n_fitted == 3 and method.n_since_refit == 0
    surrogate = method.surrogate
    assert isinstance(surrogate, ContextualOptimizer) and surrogate.train_X.shape[0] == M + 3
    assert torch.equal(surrogate.train_X[:M], method.points_of(earlier.weights))  # projected anew ...
    assert not torch.equal(surrogate.train_X[:M], before)  # ... into a space that moved
    assert torch.equal(surrogate.train_C[:M], earlier.contexts)
    box = method._search_box()
    assert (box[0] >= method.box[0] - 1e-12).all() and (box[1] <= method.box[1] + 1e-12).all()
    assert (box[1] - box[0] < method.box[1] - method.box[0]).any()  # a trust region inside the box


def test_adaptive_warm_started_state_round_trip_mid_run(earlier_runs, demos):
    method, earlier, task, data = adaptive(demos, earlier_runs)
    method.warm_start(earlier)
    reference = drive(method, task, data, 6)
    first, _, _, _ = adaptive(demos, earlier_runs)
    first.warm_start(earlier)
    head = drive(first, task, data, 4)  # a refit after 3
    [pending] = first.ask()
    buffer = io.BytesIO()
    torch.save(first.state_dict(), buffer)
    buffer.seek(0)
    second, _, _, _ = adaptive(demos, earlier_runs)  # not warm-started: the state brings it all
    second.load_state_dict(torch.load(buffer, weights_only=True))
    assert isinstance(second.surrogate, ContextualOptimizer) and torch.equal(second.earlier.weights, earlier.weights)
    [again] = list(second.pending.values())
    assert torch.equal(again.weights, pending.weights)
    reward = task.rollout(data.promp.trajectory(again.weights, data.n_steps)).reward
    second.tell([again], [reward])
    tail = drive(second, task, data, 1)  # the second refit, after the reload
    for (w, r), (w_ref, r_ref) in zip(head + [(again.weights, reward)] + tail, reference, strict=True):
        assert torch.equal(w, w_ref) and r == r_ref
