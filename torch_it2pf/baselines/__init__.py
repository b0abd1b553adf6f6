"""Baselines the paper compares GP-IT2PFL against (Table I): a neural network and GP regression,
on the regressor interface they share (:class:`BaseRegressor`)."""

from ._base import BaseRegressor, RegressorConfig
from ._exact_gp import rbf_posterior_mean
from ._features import backward_difference_step
from .gp_regression import GPRegressor, GPRegressorConfig
from .neural_network import NeuralNetworkConfig, NeuralNetworkRegressor

__all__ = [
    "BaseRegressor",
    "GPRegressor",
    "GPRegressorConfig",
    "NeuralNetworkConfig",
    "NeuralNetworkRegressor",
    "RegressorConfig",
    "backward_difference_step",
    "rbf_posterior_mean",
]
