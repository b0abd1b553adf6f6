"""Closed-form GP posterior of the membership functions (eq 16-19), in plain, scriptable torch.

These functions evaluate what GPyTorch fitted (see :mod:`torch_it2pf.membership.gp_membership`)
without GPyTorch at run time, so the membership layer runs inside a TorchScript control loop and
stays differentiable in every hyperparameter for gradient tuning.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["cholesky_with_jitter", "interval_bounds", "rbf_kernel", "rbf_posterior"]


def rbf_kernel(a: Tensor, b: Tensor, outputscale: Tensor, lengthscale: Tensor) -> Tensor:
    """Squared-exponential kernel of eq 16, batched over rules.

    Args:
        a: ``(l, M, n)`` or ``(M, n)`` inputs.
        b: ``(l, K, n)`` or ``(K, n)`` inputs.
        outputscale: ``(l,)`` kernel variance sigma_kappa^2.
        lengthscale: ``(l,)`` length scale eta_kappa.

    Returns:
        ``(l, M, K)`` kernel matrices.
    """
    ell = lengthscale.reshape(-1, 1, 1)
    if a.dim() == 2:
        a = a.unsqueeze(0)
    if b.dim() == 2:
        b = b.unsqueeze(0)
    a = a / ell
    b = b / ell
    cross = a @ b.transpose(-1, -2)
    sq = (a * a).sum(-1).unsqueeze(-1) + (b * b).sum(-1).unsqueeze(-2) - 2.0 * cross
    return outputscale.reshape(-1, 1, 1) * torch.exp(-0.5 * sq.clamp_min(0.0))


def cholesky_with_jitter(matrix: Tensor, max_tries: int = 6) -> Tensor:
    """Cholesky factor of a batch of SPD matrices, adding jitter that grows tenfold on failure.

    Args:
        matrix: ``(*batch, m, m)`` symmetric positive (semi)definite matrices.
        max_tries: how many growing jitter levels to try after the plain factorisation.

    Returns:
        ``(*batch, m, m)`` lower-triangular factors.
    """
    chol, info = torch.linalg.cholesky_ex(matrix)
    if not bool((info > 0).any()):
        return chol
    eye = torch.eye(matrix.shape[-1], dtype=matrix.dtype, device=matrix.device)
    scale = matrix.diagonal(dim1=-2, dim2=-1).abs().mean().clamp_min(1.0)
    jitter = 100.0 * torch.finfo(matrix.dtype).eps * scale
    for _ in range(max_tries):
        chol, info = torch.linalg.cholesky_ex(matrix + jitter * eye)
        if not bool((info > 0).any()):
            return chol
        jitter = jitter * 10.0
    raise ValueError(
        "GP covariance is not positive definite even with jitter "
        f"{float(jitter):.3g}; check the kernel hyperparameters"
    )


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
    k_star = rbf_kernel(train_x, query, outputscale, lengthscale)  # (l, m, B)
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
