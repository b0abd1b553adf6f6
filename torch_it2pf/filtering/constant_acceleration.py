"""Constant-acceleration (white-noise-jerk) motion model per dimension, as fx/hx plus Q/R.

State per dimension ``[position, velocity, acceleration]``; the jerk is constant over each sample
interval and white across intervals with standard deviation ``sigma_j``:
``F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]``, ``G = [dt^3/6, dt^2/2, dt]^T``,
``Q = sigma_j^2 G G^T``, measurement ``H = [1, 0, 0]``, ``R = sigma_r^2``. For ``n`` dimensions the
state is ``[p_1, v_1, a_1, p_2, v_2, a_2, ...]`` (dimension-major) and every matrix is block
diagonal.
"""

from typing import NamedTuple

import torch
from torch import Tensor, nn

__all__ = ["ConstantAccelerationModel", "LinearMap", "ca_block", "constant_acceleration_model"]


class LinearMap(nn.Module):
    """``x -> x @ M^T`` over the last dimension: a linear fx or hx for the UKF.

    Args:
        matrix: ``M``, shape ``(out, in)``.
    """

    matrix: Tensor

    def __init__(self, matrix: Tensor):
        super().__init__()
        self.register_buffer("matrix", matrix.clone())

    def forward(self, x: Tensor) -> Tensor:
        """Map ``x (*batch, in)`` to ``(*batch, out)``."""
        return x @ self.matrix.transpose(-1, -2)


class ConstantAccelerationModel(NamedTuple):
    """The model for :class:`~torch_it2pf.filtering.UnscentedKalmanFilter`.

    Attributes:
        fx: process model (``LinearMap`` of ``transition``).
        hx: measurement model (``LinearMap`` of ``observation``).
        process_noise: ``Q``, shape ``(3 n, 3 n)``.
        measurement_noise: ``R``, shape ``(n, n)``.
        transition: ``F``, shape ``(3 n, 3 n)``.
        observation: ``H``, shape ``(n, 3 n)``.
    """

    fx: LinearMap
    hx: LinearMap
    process_noise: Tensor
    measurement_noise: Tensor
    transition: Tensor
    observation: Tensor


def ca_block(
    dt: float, jerk_std: float, dtype: torch.dtype = torch.float64
) -> tuple[Tensor, Tensor]:
    """Per-dimension transition ``F (3, 3)`` and process noise ``Q (3, 3)``.

    Args:
        dt: sample time in seconds, ``> 0``.
        jerk_std: ``sigma_j``, standard deviation of the piecewise-constant jerk (units of the
            signal per s^3), ``>= 0``.
        dtype: floating dtype of the matrices.
    """
    if not dt > 0 or not jerk_std >= 0:
        raise ValueError(f"need dt > 0 and process_noise >= 0, got dt={dt}, {jerk_std}")
    transition = torch.tensor(
        [[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]], dtype=dtype
    )
    gain = torch.tensor([dt**3 / 6.0, dt * dt / 2.0, dt], dtype=dtype)
    return transition, jerk_std**2 * torch.outer(gain, gain)


def constant_acceleration_model(
    dt: float,
    n_dims: int,
    *,
    process_noise: float,
    measurement_noise: float,
    dtype: torch.dtype = torch.float64,
) -> ConstantAccelerationModel:
    """Constant-acceleration model of ``n_dims`` independent dimensions.

    Args:
        dt: sample time in seconds, ``> 0``.
        n_dims: number of measured dimensions ``n``; the state has ``3 n`` entries.
        process_noise: ``sigma_j``, jerk standard deviation (signal units / s^3).
        measurement_noise: ``sigma_r``, measurement noise standard deviation (signal units), > 0.
        dtype: floating dtype of the matrices.

    Returns:
        :class:`ConstantAccelerationModel` (fx, hx, Q, R and the matrices F, H).
    """
    if n_dims < 1:
        raise ValueError(f"n_dims must be >= 1, got {n_dims}")
    if not measurement_noise > 0:
        raise ValueError(f"measurement_noise must be > 0, got {measurement_noise}")
    block_f, block_q = ca_block(dt, process_noise, dtype)
    eye = torch.eye(n_dims, dtype=dtype)
    transition, noise = torch.kron(eye, block_f), torch.kron(eye, block_q)
    observation = torch.kron(eye, torch.tensor([[1.0, 0.0, 0.0]], dtype=dtype))
    return ConstantAccelerationModel(
        fx=LinearMap(transition),
        hx=LinearMap(observation),
        process_noise=noise,
        measurement_noise=measurement_noise**2 * eye,
        transition=transition,
        observation=observation,
    )
