"""Closed-form GP posterior of the membership functions (eq 16-19), in plain, scriptable torch.

These functions evaluate what GPyTorch fitted (see :mod:`torch_it2pf.membership.gp_membership`)
without GPyTorch at run time, so the membership layer runs inside a TorchScript control loop and
stays differentiable in every hyperparameter for gradient tuning.
"""

from __future__ import annotations

import torch
from torch import Tensor

from torch_it2pf.linalg import rbf_kernel

__all__ = ["interval_bounds", "rbf_posterior"]


def rbf_posterior(
    query: Tensor,
    train_x: Tensor,
    chol: Tensor,
    weights: Tensor,
    outputscale: Tensor,
    lengthscale: Tensor,
) -> tuple[Tensor, Tensor]:
    """Posterior correction and standard deviation of eq 18 at the query points.

    ``mean = mu(query) + correction`` where ``correction = k(Z*, z)^T (K + s^2 I)^-1 (Omega - mu)``.

    Args:
        query: ``(B, n)`` query inputs (the filtered z-scores).
        train_x: ``(m, n)`` observation inputs Z*.
        chol: ``(l, m, m)`` Cholesky factor of ``K(Z*, Z*) + sigma_eps^2 I`` per rule.
        weights: ``(l, m)`` ``(K + sigma_eps^2 I)^-1 (Omega* - mu(Z*))`` per rule.
        outputscale: ``(l,)`` sigma_kappa^2.
        lengthscale: ``(l,)`` eta_kappa.

    Returns:
        ``(correction, std)``, each ``(B, l)``: the additive posterior-mean correction and the
        latent posterior standard deviation sigma_omega.
    """
    k_star = rbf_kernel(train_x, query, lengthscale, outputscale)  # (l, m, B)
    correction = (weights.unsqueeze(-1) * k_star).sum(-2)  # (l, B)
    v = torch.linalg.solve_triangular(chol, k_star, upper=False)  # (l, m, B)
    variance = outputscale.unsqueeze(-1) - (v * v).sum(-2)
    # Floor above float32's smallest normal so sqrt stays differentiable at zero variance.
    std = torch.sqrt(variance.clamp_min(1e-30))
    return correction.transpose(0, 1), std.transpose(0, 1)


def interval_bounds(mean: Tensor, std: Tensor, alpha: Tensor) -> tuple[Tensor, Tensor]:
    """LMF and UMF of eq 19, clamped so that ``0 <= lower <= upper <= 1`` (eq 19-20).

    Args:
        mean: ``(*batch, l)`` posterior mean grades.
        std: ``(*batch, l)`` posterior standard deviations (non-negative).
        alpha: scalar confidence coefficient (1.96 in the paper).

    Returns:
        ``(lower, upper)`` each ``(*batch, l)``.
    """
    half = alpha * std
    return (mean - half).clamp(0.0, 1.0), (mean + half).clamp(0.0, 1.0)
