"""Baselines the paper compares GP-IT2PFL against (Table I): a neural network and GP regression."""

from .gp_regression import GPRegressor, GPRegressorConfig
from .neural_network import NeuralNetworkConfig, NeuralNetworkRegressor

__all__ = [
    "GPRegressor",
    "GPRegressorConfig",
    "NeuralNetworkConfig",
    "NeuralNetworkRegressor",
]
