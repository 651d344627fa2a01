"""The reprojection study of experiments/reprojection.py (paper Figs. 3-6) on a small budget."""

import csv

from toolkit.reprojection import SECTION, run_reprojection_study

from torchlatent.cli.config import load_config


def test_reprojection_study(tmp_path):
    config = load_config("experiments/configs/reprojection.yaml",
                         ["reprojection.n_splits=2", "task.n_demos=12", "method.mi_gplvm.latent_dim=2",
                          f"output.dir={tmp_path}"], sections=SECTION)
    summary = run_reprojection_study(config)
    with (tmp_path / "reprojection.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 12  # splits x models x demos
    assert sum(r["set"] == "validation" for r in rows) == 2 * 2 * 4  # 30 % of 12, rounded
    assert set(summary) == {"gplvm/train", "gplvm/validation", "mi-gplvm/train", "mi-gplvm/validation"}
    assert all(float(r["trajectory_error_m"]) >= 0 for r in rows)
    assert (tmp_path / "reprojection.png").stat().st_size > 0
