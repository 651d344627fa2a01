"""torchlatent: sample-efficient robot motion learning in a GPLVM latent space.

Data flow: demos (N, T, r) -> ProMP weights W (N, D) -> MI(W, R) (D,) -> MI-GPLVM latent X (N, Q)
-> UCB on the latent box -> decoded trajectory -> task rollout -> reward.
"""

from .bo import LatentBO
from .gplvm import MIGPLVM
from .history import History, RolloutRecord
from .loop import LatentModel, fit_latent_model, run_latent_bo
from .mi import mutual_information
from .promp import ProMP
from .task import Rollout, Task

__all__ = [
    "History",
    "LatentBO",
    "LatentModel",
    "MIGPLVM",
    "ProMP",
    "Rollout",
    "RolloutRecord",
    "Task",
    "fit_latent_model",
    "mutual_information",
    "run_latent_bo",
]
__version__ = "0.1.0"
