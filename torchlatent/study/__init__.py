"""A run on disk or in memory: the Study (ask / tell / fail), its records, and the driver that loops it."""

from torchlatent.study.checkpoint import load_checkpoint, save_checkpoint
from torchlatent.study.driver import optimize, run_latent_bo
from torchlatent.study.history import History, RolloutRecord
from torchlatent.study.run_directory import RunDirectory, RunDirectoryBusy, RunDirectoryError
from torchlatent.study.storage import InMemoryStorage, RunDirectoryStorage
from torchlatent.study.study import Study, Trial

__all__ = ["History", "InMemoryStorage", "RolloutRecord", "RunDirectory", "RunDirectoryBusy", "RunDirectoryError",
           "RunDirectoryStorage", "Study", "Trial", "load_checkpoint", "optimize", "run_latent_bo", "save_checkpoint"]
