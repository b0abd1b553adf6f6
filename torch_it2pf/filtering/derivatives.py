"""Velocity and acceleration of z-scored inputs by an unscented Kalman filter (paper eq 7).

Each input dimension is an independent constant-acceleration model
(:func:`~torch_it2pf.filtering.constant_acceleration_model` with one dimension, batched over the
``n`` dimensions). The model is linear, so the UKF is exact (it equals the Kalman filter); it runs
with ``alpha = 1, beta = 2, kappa = 0``, which keeps the sigma-point weights O(1).

Initialisation at the first sample of each episode: position = first measurement, velocity =
acceleration = 0, covariance ``diag(sigma_r^2, initial_std[0]^2, initial_std[1]^2)``, and that
prior is updated with the first measurement.

Defaults are for z-scored signals (unit variance) sampled at 100 Hz: ``measurement_noise`` = 0.05
(noise std in z units) and ``process_noise`` = 1000 (white-jerk std in z units / s^3),
``initial_std`` = (3 z/s, 30 z/s^2).
"""

from collections.abc import Sequence

import torch
from torch import Tensor

from ._checks import check_trailing
from .constant_acceleration import constant_acceleration_model
from .ukf import UnscentedKalmanFilter

__all__ = [
    "DEFAULT_INITIAL_STD",
    "DEFAULT_MEASUREMENT_NOISE",
    "DEFAULT_PROCESS_NOISE",
    "estimate_derivatives",
    "initial_covariance",
]

DEFAULT_PROCESS_NOISE = 1000.0
DEFAULT_MEASUREMENT_NOISE = 0.05
DEFAULT_INITIAL_STD = (3.0, 30.0)


def initial_covariance(
    measurement_noise: float, initial_std: Sequence[float], dtype: torch.dtype
) -> Tensor:
    """Prior covariance ``diag(sigma_r^2, sigma_v0^2, sigma_a0^2)`` of one dimension, ``(3, 3)``."""
    if len(initial_std) != 2 or not all(v > 0 for v in initial_std):
        raise ValueError(f"initial_std must be two positive floats, got {initial_std}")
    stds = torch.tensor([measurement_noise, *initial_std], dtype=dtype)
    return torch.diag(stds.square())


def _segments(n_steps: int, episode_starts: Sequence[int] | Tensor | None) -> list[int]:
    if episode_starts is None:
        return [0, n_steps]
    starts = [int(s) for s in torch.as_tensor(episode_starts).flatten().tolist()]
    starts = [s for s in starts if s != 0]
    if any(s < 0 or s >= n_steps for s in starts) or starts != sorted(set(starts)):
        raise ValueError(
            f"episode_starts must be strictly increasing indices in [0, {n_steps}), got {starts}"
        )
    return [0, *starts, n_steps]


def estimate_derivatives(
    x: Tensor,
    dt: float,
    *,
    causal: bool = False,
    process_noise: float = DEFAULT_PROCESS_NOISE,
    measurement_noise: float = DEFAULT_MEASUREMENT_NOISE,
    initial_std: Sequence[float] = DEFAULT_INITIAL_STD,
    episode_starts: Sequence[int] | Tensor | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Filtered position, velocity and acceleration of a sampled signal.

    Offline (``causal=False``): RTS-smoothed position and velocity, and the paper's forward
    difference ``a_i = (v_{i+1} - v_i) / dt`` of the smoothed velocity (backward difference at
    the last sample of each episode). Causal (``causal=True``): the forward filter's position,
    velocity and acceleration states, which use no later sample; this is what
    :class:`~torch_it2pf.filtering.DerivativeFilter` computes when streaming.

    Accuracy, measured on ``z = sqrt(2) sin(2 pi f t)`` plus N(0, 0.05^2) noise at 100 Hz with the
    defaults (RMS error after a 1 s settling time; position in z, velocity in z/s, acceleration in
    z/s^2; the true RMS velocity is ``2 pi f``, acceleration ``(2 pi f)^2``)::

        f       offline pos / vel / acc     causal pos / vel / acc
        0.5 Hz  0.014 / 0.21 / 4.5          0.030 / 0.81 / 11
        1 Hz    0.014 / 0.21 / 4.8          0.031 / 1.01 / 20
        2 Hz    0.016 / 0.30 / 14           0.081 / 4.96 / 139

    Raw differences of the noisy samples give a velocity error of 7.1 z/s. Causal estimates lag
    above ~1 Hz (raise ``process_noise`` for faster motion, at the cost of more noise).
    ``tests/test_filtering.py`` asserts these figures with a 1.5x margin.

    Args:
        x: z-scored samples, shape ``(*batch, T, n)``.
        dt: sample time in seconds, ``> 0``.
        causal: use the forward filter only (see above).
        process_noise: white-jerk standard deviation ``sigma_j`` (z units / s^3).
        measurement_noise: measurement noise standard deviation ``sigma_r`` (z units).
        initial_std: prior standard deviation of velocity and acceleration at an episode start.
        episode_starts: indices where a new episode starts (the filter restarts there).

    Returns:
        ``(position, velocity, acceleration)``, each of shape ``(*batch, T, n)``.

    Raises:
        ValueError: on a wrong shape, NaN/inf, bad noise parameters or episode starts, or an
            episode shorter than 2 samples in the offline mode.
    """
    if x.dim() < 2 or x.shape[-2] < 1 or x.shape[-1] < 1:
        raise ValueError(f"x must have shape (*batch, T, n) with T, n >= 1, got {tuple(x.shape)}")
    check_trailing("x", x, tuple(x.shape[-2:]), "(*batch, T, n)")
    bounds = _segments(x.shape[-2], episode_starts)
    if not causal and min(b - a for a, b in zip(bounds[:-1], bounds[1:], strict=True)) < 2:
        raise ValueError("the offline mode needs at least 2 samples per episode; use causal=True")
    model = constant_acceleration_model(
        dt, 1, process_noise=process_noise, measurement_noise=measurement_noise, dtype=x.dtype
    )
    ukf = UnscentedKalmanFilter(
        model.fx, model.hx, model.process_noise, model.measurement_noise, alpha=1.0
    ).to(x.device)
    cov0 = initial_covariance(measurement_noise, initial_std, x.dtype).to(x.device)
    per_dim = x.transpose(-1, -2).unsqueeze(-1)  # (*batch, n, T, 1)
    parts = []
    for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
        zs = per_dim[..., start:stop, :]
        first = zs[..., 0, :]
        mean0 = torch.cat([first, torch.zeros_like(first), torch.zeros_like(first)], dim=-1)
        means, covs = ukf.filter(zs, mean0, cov0)
        if not causal:
            means, _ = ukf.smooth(means, covs)
            velocity = means[..., 1]
            accel = torch.diff(velocity, dim=-1) / dt
            means = torch.stack(
                [means[..., 0], velocity, torch.cat([accel, accel[..., -1:]], -1)], -1
            )
        parts.append(means)
    states = torch.cat(parts, dim=-2).transpose(-2, -3)  # (*batch, T, n, 3)
    return states[..., 0], states[..., 1], states[..., 2]
