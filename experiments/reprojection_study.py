"""Reprojection study of the MI weighting: estimators, weightings, demo counts, reward-aware models.

    python experiments/reprojection_study.py experiments/configs/reprojection_study.yaml [key=value ...]

Writes summary.json and cache/ (one file per fit: a rerun only fits what is missing) to ``output``,
``results``.json (medians over the outer splits, one record per setting and set), ``results``.md
(the tables) and the figure ``figure`` (paths relative to the working directory).
"""

import json
import time
from pathlib import Path

from toolkit.reprojection_report import plot_summary, records, tables
from toolkit.reprojection_study import load_study_config, run_study
from toolkit.script import config_arguments, run_script


def main() -> None:
    start = time.perf_counter()
    config = load_study_config(*config_arguments())
    summary = run_study(config)
    results = Path(config["results"])
    results.parent.mkdir(parents=True, exist_ok=True)
    results.with_suffix(".json").write_text(json.dumps(records(summary), indent=1) + "\n")
    results.with_suffix(".md").write_text(tables(summary))
    plot_summary(summary, Path(config["figure"]))
    print(tables(summary))
    print(f"run time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    run_script(main)
