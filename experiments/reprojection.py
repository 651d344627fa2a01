"""Reprojection study, GPLVM vs MI-GPLVM (paper Figs. 3-6).

    python experiments/reprojection.py experiments/configs/reprojection.yaml [key=value ...]

Writes reprojection.csv (one row per trajectory, split and model), summary.json (medians) and
reprojection.png to output.dir.
"""

import json

from toolkit.reprojection import SECTION, run_reprojection_study
from toolkit.script import config_arguments, run_script

from torchlatent.cli.config import load_config


def main() -> None:
    config = load_config(*config_arguments(), sections=SECTION)
    print(json.dumps(run_reprojection_study(config), indent=2))


if __name__ == "__main__":
    run_script(main)
