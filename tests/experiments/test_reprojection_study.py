import pytest
import torch
from scipy.stats import spearmanr
from toolkit.reprojection_report import records, tables
from toolkit.reprojection_study import (
    load_study_config,
    make_model,
    rank_stability,
    reprojection_errors,
    spearman,
    splits,
)

from torchlatent.tasks import FeedingTask

CONFIG = "experiments/configs/reprojection_study.yaml"


def test_spearman_matches_scipy_with_ties():
    g = torch.Generator().manual_seed(0)
    a = torch.randint(0, 5, (33,), generator=g).double()
    b = a + torch.randint(0, 3, (33,), generator=g).double()
    assert abs(spearman(a, b) - spearmanr(a.numpy(), b.numpy()).statistic) < 1e-12


def test_splits_are_disjoint_and_inner_splits_stay_in_training():
    for split in splits(50, 3, 0.7, 0.7, seed=0):
        train, validation = split["outer"]
        inner_train, inner_validation = split["inner"]
        assert len(train) == 35 and sorted(train + validation) == list(range(50))
        assert sorted(inner_train + inner_validation) == sorted(train) and len(inner_train) == 24


def test_shipped_config_loads_and_builds_every_setting():
    config = load_study_config(CONFIG)
    assert "gplvm" in config["settings"] and "mi-gplvm" in config["settings"]
    for options in config["settings"].values():
        make_model(options, config["latent_dim"])


@pytest.mark.parametrize("override, match", [
    (["n_split=3"], "unknown config key"),
    (["train_fraction=1.5"], "train_fraction"),
    (["settings={bad: {wieghting: none}}"], "settings.bad"),
    (["demo_count_settings=[nope]"], "demo_count_settings"),
])
def test_bad_config(override, match):
    with pytest.raises(ValueError, match=match):
        load_study_config(CONFIG, override)


def test_bad_model_option():
    with pytest.raises(ValueError, match="setting option 'model'"):
        make_model({"model": "pca"}, 4)


def test_promp_reference_errors_are_the_fit_residuals():
    task = FeedingTask()
    demos = task.load_demonstrations()[:8]
    rewards = torch.tensor([task.reward(d) for d in demos], dtype=torch.float64)
    errors = reprojection_errors({"model": "promp"}, demos, rewards, task.bowl, [0, 1, 2, 3, 4, 5], [6, 7], 4, 11)
    assert len(errors["training"]["reward_error"]) == 6 and len(errors["validation"]["trajectory_error_m"]) == 2
    assert max(errors["training"]["trajectory_error_m"] + errors["validation"]["trajectory_error_m"]) < 0.005


def test_rank_stability_of_identical_subsamples_is_one():
    g = torch.Generator().manual_seed(1)
    W = torch.randn(30, 4, generator=g, dtype=torch.float64)
    R = W[:, 0] + 0.5 * W[:, 1] + 0.1 * torch.randn(30, generator=g, dtype=torch.float64)
    reference = torch.tensor([4.0, 3.0, 2.0, 1.0], dtype=torch.float64)
    out = rank_stability(W, R, {"estimator": "knn", "correction": None}, 3, 1.0, 0, reference)
    assert abs(out["spearman_between_subsamples"] - 1) < 1e-12 and out["max_mi"] > 0.3


def test_records_have_the_published_keys():
    row = {"trajectory_error_m": 0.01, "reward_error": 1e-3, "trajectory_error_m_q25": 0.0,
           "trajectory_error_m_q75": 0.0, "reward_error_q25": 0.0, "reward_error_q75": 0.0}
    summary = {"selected": "gplvm", "demo_counts": [], "stability": [],
               "grid": [{"setting": "gplvm", "stage": stage, "set": s, **row}
                        for stage in ("outer", "inner") for s in ("training", "validation")]}
    out = records(summary)
    assert [set(r) for r in out] == [{"setting", "set", "trajectory_error_m", "reward_error"}] * 2
    assert [r["set"] for r in out] == ["training", "validation"] and "gplvm" in tables(summary)
