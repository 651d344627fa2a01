"""The leaderboard report of experiments/leaderboard.py: figures of run directories, kept rows."""

import json
import math

import pytest
from leaderboard import headline, keep_rows, report

STORED = {"V1": {"kind": "via-point", "methods": {
    "bo-full": {"runs": 10, "executions": 30, "best_mm": 0.1, "le_0.2mm": 8, "to_1mm": 3.0},
    "mi-gplvm": {"runs": 10, "executions": 30, "best_mm": 2.1, "le_0.2mm": 0, "to_1mm": None}}}}


def test_kept_rows_fill_what_the_runs_lack_and_are_marked(tmp_path):
    text, data = report(tmp_path, STORED)
    rows = data["V1"]["methods"]
    assert rows["mi-gplvm"]["kept"] and math.isinf(rows["mi-gplvm"]["to_1mm"])  # null = never reached
    assert data["V1"]["best"] == "bo-full" and data["V1"]["margin"].startswith("21.00x closer")
    assert "| bo-full (kept) | 10 | 0.100 | 8/10 | 3 |" in text


def test_a_row_of_the_runs_wins_over_a_kept_row():
    data = {"V1": {"kind": "via-point", "methods": {"bo-full": {"runs": 3, "best_mm": 0.5}}}}
    keep_rows(data, json.loads(json.dumps(STORED)))
    assert data["V1"]["methods"]["bo-full"] == {"runs": 3, "best_mm": 0.5}
    assert data["V1"]["methods"]["mi-gplvm"]["kept"] is True


@pytest.mark.parametrize("kind, better, worse", [
    ("via-point", {"best_mm": 0.1}, {"best_mm": 0.2}),
    ("reach", {"within_1mm": 8, "best_mm": 0.9}, {"within_1mm": 2, "best_mm": 0.1}),
    ("feeding", {"to_3mm": 30, "best_mm": 1.0}, {"to_3mm": 40, "best_mm": 0.5})])
def test_headline_orders_by_the_kind_s_figure(kind, better, worse):
    assert headline(kind, better) < headline(kind, worse)


def test_a_method_with_few_finished_runs_is_shown_but_not_ranked(tmp_path):
    stored = json.loads(json.dumps(STORED))
    stored["V1"]["methods"]["reps-eps1"] = {"runs": 2, "executions": 30, "best_mm": 0.01, "le_0.2mm": 2, "to_1mm": 2}
    text, data = report(tmp_path, stored)
    assert data["V1"]["best"] == "bo-full"  # 2 runs of 10 do not rank, however close they got
    assert "| reps-eps1 (kept) (partial: not ranked) | 2 | 0.010 |" in text


def test_the_config_keeps_the_new_bowl_section():
    from leaderboard import CONFIG, _contextual_script

    from torchlatent.cli.config import load_config

    config = load_config(CONFIG, sections=_contextual_script().SECTION)
    assert config["contextual"]["new_bowl_methods"] == ["mi-gplvm", "mi-gplvm-adaptive", "mi-gplvm-hybrid"]
