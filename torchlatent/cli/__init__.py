"""The ``torchlatent`` command and what it reads and writes: the config schema, the runner, sweeps, plots."""

from torchlatent.cli.command import main

__all__ = ["main"]
