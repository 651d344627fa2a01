"""Latent-variable models of the (weighted) ProMP weights: the GPLVMs and the fitted latent model."""

from torchlatent.models.bayesian_gplvm import BayesianMIGPLVM
from torchlatent.models.gplvm import GPLVM, MIGPLVM, LatentBox
from torchlatent.models.latent_model import LatentModel, fit_latent_model
from torchlatent.models.supervised_gplvm import SupervisedGPLVM

__all__ = ["BayesianMIGPLVM", "GPLVM", "LatentBox", "LatentModel", "MIGPLVM", "SupervisedGPLVM", "fit_latent_model"]
