"""Batched unscented Kalman filter and unscented RTS smoother with explicit state.

The filter carries ``(mean (*batch, s), cov (*batch, s, s))`` in and out, so the same object
streams and filters whole sequences. Sigma points are redrawn from the current Gaussian at every
predict and update (no hidden state between the two); covariances are symmetrised after each
update and factored with :func:`~torch_it2pf.linalg.cholesky_with_jitter`. The paper uses a
UKF for the derivatives of eq 7; :mod:`~torch_it2pf.filtering.derivatives` applies it.
"""

from collections.abc import Callable

import torch
from torch import Tensor, nn

from torch_it2pf._validation import check_finite
from torch_it2pf.linalg import cholesky_with_jitter, symmetrize

from ._checks import check_trailing
from .sigma_points import (
    COVARIANCE_HINT,
    MerweSigmaPoints,
    unscented_transform,
    weighted_outer,
)

__all__ = ["UnscentedKalmanFilter"]

Model = Callable[[Tensor], Tensor]


class UnscentedKalmanFilter(nn.Module):
    """Unscented Kalman filter with Merwe scaled sigma points and additive noise.

    Args:
        fx: process model mapping sigma points ``(*batch, S, s)`` to ``(*batch, S, s)``; a callable
            or an ``nn.Module`` (registered as a submodule, so ``.to()`` moves it).
        hx: measurement model mapping ``(*batch, S, s)`` to ``(*batch, S, m)``.
        process_noise: process noise covariance ``Q``, shape ``(s, s)`` or ``(*batch, s, s)``.
        measurement_noise: measurement noise covariance ``R``, shape ``(m, m)`` or
            ``(*batch, m, m)``.
        alpha, beta, kappa: Merwe sigma-point parameters (see :class:`MerweSigmaPoints`).
    """

    process_noise: Tensor
    measurement_noise: Tensor

    def __init__(
        self,
        fx: Model,
        hx: Model,
        process_noise: Tensor,
        measurement_noise: Tensor,
        *,
        alpha: float = 1e-3,
        beta: float = 2.0,
        kappa: float = 0.0,
    ):
        super().__init__()
        for name, noise in (
            ("process_noise", process_noise),
            ("measurement_noise", measurement_noise),
        ):
            check_finite(noise, name)
            if noise.dim() < 2 or noise.shape[-1] != noise.shape[-2]:
                raise ValueError(f"{name} must have shape (*batch, k, k), got {tuple(noise.shape)}")
        self.fx, self.hx = fx, hx
        self.register_buffer("process_noise", process_noise.clone())
        self.register_buffer("measurement_noise", measurement_noise.clone())
        self.n_state, self.n_meas = process_noise.shape[-1], measurement_noise.shape[-1]
        self.sigma = MerweSigmaPoints(self.n_state, alpha, beta, kappa)

    def _check_state(self, mean: Tensor, cov: Tensor) -> None:
        s = self.n_state
        check_trailing("mean", mean, (s,), f"(*batch, {s})")
        check_trailing("cov", cov, (s, s), f"(*batch, {s}, {s})")
        dtype = self.process_noise.dtype
        if mean.dtype != dtype or cov.dtype != dtype:
            raise ValueError(
                f"mean ({mean.dtype}) and cov ({cov.dtype}) must have the filter's dtype {dtype}"
            )

    def _propagate(self, mean: Tensor, cov: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Predicted mean and covariance and the state/prediction cross-covariance."""
        points = self.sigma.points(mean, cov)
        moved = self.fx(points)
        if moved.shape != points.shape:
            raise ValueError(f"fx must keep shape {tuple(points.shape)}, gave {tuple(moved.shape)}")
        wm, wc = self.sigma.weights(mean.dtype, mean.device)
        pred_mean, pred_cov, dev = unscented_transform(moved, wm, wc, self.process_noise)
        cross = weighted_outer(wc, points - mean.unsqueeze(-2), dev)
        return pred_mean, symmetrize(pred_cov), cross

    def _update(self, mean: Tensor, cov: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
        points = self.sigma.points(mean, cov)
        predicted = self.hx(points)
        if predicted.shape != points.shape[:-1] + (self.n_meas,):
            raise ValueError(
                f"hx must return (*batch, S, {self.n_meas}), gave {tuple(predicted.shape)}"
            )
        wm, wc = self.sigma.weights(mean.dtype, mean.device)
        z_mean, z_cov, z_dev = unscented_transform(predicted, wm, wc, self.measurement_noise)
        cross = weighted_outer(wc, points - mean.unsqueeze(-2), z_dev)
        gain = torch.cholesky_solve(
            cross.transpose(-1, -2), cholesky_with_jitter(z_cov, COVARIANCE_HINT)
        ).transpose(-1, -2)
        new_mean = mean + (gain @ (z - z_mean).unsqueeze(-1)).squeeze(-1)
        new_cov = cov - gain @ z_cov @ gain.transpose(-1, -2)
        return new_mean, symmetrize(new_cov)

    def predict(self, mean: Tensor, cov: Tensor) -> tuple[Tensor, Tensor]:
        """Time update: ``(mean (*batch, s), cov (*batch, s, s))`` one step ahead."""
        self._check_state(mean, cov)
        pred_mean, pred_cov, _ = self._propagate(mean, cov)
        return pred_mean, pred_cov

    def update(self, mean: Tensor, cov: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
        """Measurement update of ``(mean (*batch, s), cov (*batch, s, s))`` by ``z (*batch, m)``.

        ``K = C S^-1`` with the unscented measurement covariance ``S`` (plus ``R``) and
        state/measurement cross-covariance ``C``; ``mean + K (z - z_hat)``, ``cov - K S K^T``.
        """
        self._check_state(mean, cov)
        check_trailing("z", z, (self.n_meas,), f"(*batch, {self.n_meas})")
        return self._update(mean, cov, z)

    def step(self, mean: Tensor, cov: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
        """Predict then update: the posterior at time t from the one at t - 1 and ``z_t``."""
        mean, cov = self.predict(mean, cov)
        return self.update(mean, cov, z)

    def forward(self, zs: Tensor, mean0: Tensor, cov0: Tensor) -> tuple[Tensor, Tensor]:
        """Same as :meth:`filter`."""
        return self.filter(zs, mean0, cov0)

    def filter(self, zs: Tensor, mean0: Tensor, cov0: Tensor) -> tuple[Tensor, Tensor]:
        """Filter a sequence.

        ``(mean0, cov0)`` is the prior of the state at the time of the first measurement: it is
        updated with ``zs[..., 0, :]``, then every later sample is a :meth:`step`.

        Args:
            zs: measurements, shape ``(*batch, T, m)``, ``T >= 1``.
            mean0: prior mean, shape ``(*batch, s)`` (broadcastable).
            cov0: prior covariance, shape ``(*batch, s, s)`` (broadcastable).

        Returns:
            Filtered ``(means (*batch, T, s), covs (*batch, T, s, s))``.
        """
        check_trailing("zs", zs, (self.n_meas,), f"(*batch, T, {self.n_meas})")
        if zs.dim() < 2 or zs.shape[-2] < 1:
            raise ValueError(f"zs must have shape (*batch, T, {self.n_meas}) with T >= 1")
        self._check_state(mean0, cov0)
        try:
            batch = torch.broadcast_shapes(zs.shape[:-2], mean0.shape[:-1], cov0.shape[:-2])
        except RuntimeError as err:
            raise ValueError(f"batch shapes of zs, mean0 and cov0 do not broadcast: {err}") from err
        zs = zs.expand(batch + zs.shape[-2:])
        mean = mean0.expand(batch + (self.n_state,))
        cov = cov0.expand(batch + (self.n_state, self.n_state))
        means, covs = [], []
        for t in range(zs.shape[-2]):
            if t > 0:
                mean, cov, _ = self._propagate(mean, cov)
            mean, cov = self._update(mean, cov, zs[..., t, :])
            means.append(mean)
            covs.append(cov)
        return torch.stack(means, dim=-2), torch.stack(covs, dim=-3)

    def smooth(self, means: Tensor, covs: Tensor) -> tuple[Tensor, Tensor]:
        """Unscented Rauch-Tung-Striebel smoother (Sarkka 2008) over filtered estimates.

        Backwards from ``T - 1``: ``G_t = C_t (P^-_{t+1})^-1`` with the unscented prediction
        ``(m^-_{t+1}, P^-_{t+1})`` and cross-covariance ``C_t`` of the filtered Gaussian at t, then
        ``m^s_t = m_t + G_t (m^s_{t+1} - m^-_{t+1})`` and
        ``P^s_t = P_t + G_t (P^s_{t+1} - P^-_{t+1}) G_t^T``.

        Args:
            means: filtered means from :meth:`filter`, shape ``(*batch, T, s)``.
            covs: filtered covariances, shape ``(*batch, T, s, s)``.

        Returns:
            Smoothed ``(means (*batch, T, s), covs (*batch, T, s, s))``.
        """
        s = self.n_state
        check_trailing("means", means, (s,), f"(*batch, T, {s})")
        check_trailing("covs", covs, means.shape[-2:] + (s,), f"(*batch, T, {s}, {s})")
        mean, cov = means[..., -1, :], covs[..., -1, :, :]
        out_means, out_covs = [mean], [cov]
        for t in range(means.shape[-2] - 2, -1, -1):
            f_mean, f_cov = means[..., t, :], covs[..., t, :, :]
            pred_mean, pred_cov, cross = self._propagate(f_mean, f_cov)
            gain = torch.cholesky_solve(
                cross.transpose(-1, -2), cholesky_with_jitter(pred_cov, COVARIANCE_HINT)
            )
            gain = gain.transpose(-1, -2)
            mean = f_mean + (gain @ (mean - pred_mean).unsqueeze(-1)).squeeze(-1)
            cov = symmetrize(f_cov + gain @ (cov - pred_cov) @ gain.transpose(-1, -2))
            out_means.append(mean)
            out_covs.append(cov)
        return torch.stack(out_means[::-1], dim=-2), torch.stack(out_covs[::-1], dim=-3)
