"""torchlatent: sample-efficient robot motion learning in a GPLVM latent space.

Data flow: demos (N, T, r) -> ProMP weights W (N, D) -> MI(W, R) (D,) -> MI-GPLVM latent X (N, Q)
-> UCB on the latent box -> decoded trajectory -> task rollout -> reward.
"""

from .bo import LatentBO
from .checkpoint import load_checkpoint, save_checkpoint
from .gplvm import MIGPLVM
from .history import History, RolloutRecord
from .loop import LatentModel, fit_latent_model, run_latent_bo
from .mi import mutual_information
from .promp import ProMP
from .task import Rollout, Task
from .wrappers import FailureGuard, ReplayTask

__all__ = [
    "FailureGuard",
    "History",
    "LatentBO",
    "LatentModel",
    "MIGPLVM",
    "ProMP",
    "ReplayTask",
    "Rollout",
    "RolloutRecord",
    "Task",
    "fit_latent_model",
    "load_checkpoint",
    "mutual_information",
    "run_latent_bo",
    "save_checkpoint",
]
__version__ = "0.1.0"
