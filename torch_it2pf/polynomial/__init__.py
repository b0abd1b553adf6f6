"""Polynomial operator and consequent regressors of GP-IT2PFL (paper eq 8-11).

The ``*_core`` functions skip validation and compile with ``torch.jit.script``.
"""

from ._validation import POLYNOMIAL_TERMS
from .layer import CONSEQUENT_REGRESSORS, LayerOutput, PolynomialOperatorLayer
from .module import PolynomialRegressor
from .operator import polynomial_operator, polynomial_operator_core
from .regressor import linear_regressor, polynomial_regressor, polynomial_regressor_core

__all__ = [
    "CONSEQUENT_REGRESSORS",
    "POLYNOMIAL_TERMS",
    "LayerOutput",
    "PolynomialOperatorLayer",
    "PolynomialRegressor",
    "linear_regressor",
    "polynomial_operator",
    "polynomial_operator_core",
    "polynomial_regressor",
    "polynomial_regressor_core",
]
