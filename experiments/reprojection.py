"""Reprojection study, GPLVM vs MI-GPLVM (paper Figs. 3-6).

    python experiments/reprojection.py experiments/configs/reprojection.yaml [key=value ...]

Writes reprojection.csv (one row per trajectory, split and model), summary.json (medians) and
reprojection.png to output.dir.
"""

import json
import sys

from toolkit.reprojection import SECTION, run_reprojection_study

from torchlatent.cli.config import load_config

if __name__ == "__main__":
    config = load_config(sys.argv[1], sys.argv[2:], sections=SECTION)
    print(json.dumps(run_reprojection_study(config), indent=2))
