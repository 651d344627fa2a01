"""Learning curves of every method on the feeding task (paper Figs. 8-9).

    python experiments/learning_curves.py experiments/configs/learning_curves.yaml [key=value ...]

Runs (or resumes) the sweep of the config, then writes learning_curves.png and results.md into
output.dir.
"""

from pathlib import Path

from toolkit.curves import report_sweep
from toolkit.script import config_arguments, run_script

from torchlatent.cli.config import load_config
from torchlatent.cli.sweep import run_sweep


def main() -> None:
    config = load_config(*config_arguments())
    for line in run_sweep(config):
        print(line, flush=True)
    print(report_sweep(Path(config["output"]["dir"])))


if __name__ == "__main__":
    run_script(main)
