"""Unscented Kalman filtering and derivative estimation of the inputs (UKF, paper eq 7)."""

from .constant_acceleration import (
    ConstantAccelerationModel,
    LinearMap,
    ca_block,
    constant_acceleration_model,
)
from .derivative_filter import DerivativeFilter
from .derivatives import estimate_derivatives
from .sigma_points import MerweSigmaPoints, unscented_transform, weighted_outer
from .ukf import UnscentedKalmanFilter

__all__ = [
    "ConstantAccelerationModel",
    "DerivativeFilter",
    "LinearMap",
    "MerweSigmaPoints",
    "UnscentedKalmanFilter",
    "ca_block",
    "constant_acceleration_model",
    "estimate_derivatives",
    "unscented_transform",
    "weighted_outer",
]
