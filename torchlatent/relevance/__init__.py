"""Which weights matter: their mutual information with the reward, ARD relevance, and the weighting."""

from torchlatent.relevance.ard import ard_relevance
from torchlatent.relevance.mi import mutual_information
from torchlatent.relevance.weighting import MIWeighting

__all__ = ["MIWeighting", "ard_relevance", "mutual_information"]
