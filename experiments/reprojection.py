"""Reprojection study, GPLVM vs MI-GPLVM (paper Figs. 3-6).

    python experiments/reprojection.py experiments/configs/reprojection.yaml [key=value ...]

Writes reprojection.csv (one row per trajectory, split and model), summary.json (medians) and
reprojection.png to output.dir.
"""

import json
import sys

from toolkit.reprojection import SECTION, run_reprojection_study
from toolkit.script import run_script

from torchlatent.cli.config import load_config


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(f"usage: {sys.argv[0]} CONFIG [key=value ...]")
    config = load_config(sys.argv[1], sys.argv[2:], sections=SECTION)
    print(json.dumps(run_reprojection_study(config), indent=2))


if __name__ == "__main__":
    run_script(main)
