"""Data in, weights out: demonstrations, their loaders, and the ProMP that turns them into weights."""

from torchlatent.primitives.demos import DemoSet
from torchlatent.primitives.io import load_demonstrations, resample_to_phase, save_demonstrations
from torchlatent.primitives.promp import ProMP

__all__ = ["DemoSet", "ProMP", "load_demonstrations", "resample_to_phase", "save_demonstrations"]
