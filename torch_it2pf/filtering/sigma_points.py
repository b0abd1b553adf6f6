"""Merwe scaled sigma points and the unscented transform (Wan & van der Merwe 2000)."""

import math

import torch
from torch import Tensor

from torch_it2pf.linalg import cholesky_with_jitter

__all__ = ["MerweSigmaPoints", "unscented_transform", "weighted_outer"]

#: What to check when a covariance does not factor even with jitter.
COVARIANCE_HINT = "check the noise covariances and initial state"


class MerweSigmaPoints:
    """The ``2 s + 1`` scaled sigma points of a Gaussian and their weights.

    With ``lambda = alpha^2 (s + kappa) - s`` the points are ``m`` and ``m +/- sqrt(s + lambda)``
    times the columns of ``chol(P)``; mean weights ``W0 = lambda / (s + lambda)``,
    ``Wi = 1 / (2 (s + lambda))``; covariance weights the same except
    ``W0c = W0 + 1 - alpha^2 + beta``.

    Args:
        n_state: state dimension ``s``.
        alpha: spread of the points, ``0 < alpha``.
        beta: prior knowledge of the distribution (2 is optimal for a Gaussian).
        kappa: secondary scaling, with ``s + kappa > 0``.
    """

    def __init__(self, n_state: int, alpha: float = 1e-3, beta: float = 2.0, kappa: float = 0.0):
        if n_state < 1:
            raise ValueError(f"n_state must be >= 1, got {n_state}")
        if not alpha > 0 or not n_state + kappa > 0 or not math.isfinite(beta):
            raise ValueError(
                f"need alpha > 0, s + kappa > 0 and finite beta, got alpha={alpha}, "
                f"kappa={kappa}, beta={beta} (s={n_state})"
            )
        self.n_state = n_state
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        self.spread = alpha**2 * (n_state + kappa)  # s + lambda

    def weights(self, dtype: torch.dtype, device: torch.device) -> tuple[Tensor, Tensor]:
        """Mean and covariance weights, each of shape ``(2 s + 1,)``."""
        lam = self.spread - self.n_state
        wm = torch.full((2 * self.n_state + 1,), 0.5 / self.spread, dtype=dtype, device=device)
        wc = wm.clone()
        wm[0] = lam / self.spread
        wc[0] = lam / self.spread + 1.0 - self.alpha**2 + self.beta
        return wm, wc

    def points(self, mean: Tensor, cov: Tensor) -> Tensor:
        """Sigma points, shape ``(*batch, 2 s + 1, s)``, of ``N(mean (*batch, s), cov)``."""
        offsets = math.sqrt(self.spread) * cholesky_with_jitter(cov, COVARIANCE_HINT).transpose(
            -1, -2
        )
        centre = mean.unsqueeze(-2)
        return torch.cat([centre, centre + offsets, centre - offsets], dim=-2)


def weighted_outer(weights: Tensor, a: Tensor, b: Tensor) -> Tensor:
    """Weighted sum of outer products ``sum_s weights_s a_s b_s^T``, shape ``(*batch, i, j)``.

    Args:
        weights: per-point weights, shape ``(S,)``.
        a: first factors, shape ``(*batch, S, i)``.
        b: second factors, shape ``(*batch, S, j)``.
    """
    return (a.transpose(-1, -2) * weights) @ b


def unscented_transform(
    points: Tensor, wm: Tensor, wc: Tensor, noise: Tensor | None = None
) -> tuple[Tensor, Tensor, Tensor]:
    """Weighted mean and covariance of transformed sigma points.

    Args:
        points: transformed sigma points, shape ``(*batch, S, k)``.
        wm: mean weights, shape ``(S,)``.
        wc: covariance weights, shape ``(S,)``.
        noise: optional additive noise covariance, shape ``(k, k)`` or ``(*batch, k, k)``.

    Returns:
        ``(mean (*batch, k), cov (*batch, k, k), deviations (*batch, S, k))``.
    """
    mean = torch.matmul(wm, points)
    dev = points - mean.unsqueeze(-2)
    cov = weighted_outer(wc, dev, dev)
    if noise is not None:
        cov = cov + noise
    return mean, cov, dev
