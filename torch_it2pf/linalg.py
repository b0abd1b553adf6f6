"""Dense linear algebra shared by the filters and every GP: symmetrisation, Cholesky with jitter,
the squared-exponential kernel.

One home for each (the UKF factors its covariances, the membership GPs and the GP-regression
baseline factor their Gram matrices with the same :func:`cholesky_with_jitter`; both GPs build
those matrices with the same :func:`rbf_kernel`). :func:`rbf_kernel` and :func:`symmetrize` are
TorchScript-compatible; :func:`cholesky_with_jitter` runs where models are fitted.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["cholesky_with_jitter", "rbf_kernel", "symmetrize"]

_MAX_TRIES = 10


def symmetrize(a: Tensor) -> Tensor:
    """``(A + A^T) / 2`` over the last two dimensions, shape ``(*batch, k, k)``."""
    return 0.5 * (a + a.transpose(-1, -2))


def cholesky_with_jitter(a: Tensor, hint: str = "") -> Tensor:
    """Lower Cholesky factor of a symmetrised SPD matrix, adding jitter where it fails.

    Batch elements whose factorisation fails get ``jitter * I`` added, starting at
    ``eps(dtype) * mean(|diag|)`` (at least ``eps``) and growing tenfold per retry (at most 10
    retries); elements that factor on the first try are left exact.

    Args:
        a: ``(*batch, k, k)`` symmetric positive (semi)definite matrices.
        hint: what to check if it fails, appended to the error message.

    Returns:
        ``(*batch, k, k)`` ``L`` with ``L L^T = A (+ jitter I)``.

    Raises:
        ValueError: if some element still fails (it is far from positive semi-definite or NaN).
    """
    a = symmetrize(a)
    factor, info = torch.linalg.cholesky_ex(a)
    if not bool((info > 0).any()):
        return factor
    eye = torch.eye(a.shape[-1], dtype=a.dtype, device=a.device)
    scale = a.diagonal(dim1=-2, dim2=-1).abs().mean(-1).clamp_min(1.0)
    jitter = torch.finfo(a.dtype).eps * scale
    failed = info > 0
    for _ in range(_MAX_TRIES):
        added = torch.where(failed, jitter, torch.zeros_like(jitter))
        factor, info = torch.linalg.cholesky_ex(a + added[..., None, None] * eye)
        if not bool((info > 0).any()):
            return factor
        failed = failed | (info > 0)
        jitter = jitter * 10.0
    raise ValueError(
        f"matrix is not positive definite even with jitter {float(jitter.max() / 10.0):.3g} * I "
        f"added{'; ' + hint if hint else ''}"
    )


def rbf_kernel(a: Tensor, b: Tensor, lengthscale: Tensor, outputscale: Tensor) -> Tensor:
    """Squared-exponential kernel (eq 16), batched over ``l`` independent GPs.

    ``k(a, b) = outputscale * exp(-|a / lengthscale - b / lengthscale|^2 / 2)``, with one length
    scale per GP (isotropic, the membership GPs) or one per input dimension (ARD, the GP
    regression baseline).

    Args:
        a: ``(M, d)`` or ``(l, M, d)`` inputs.
        b: ``(K, d)`` or ``(l, K, d)`` inputs.
        lengthscale: ``(l,)`` isotropic or ``(l, d)`` ARD length scales.
        outputscale: ``(l,)`` kernel variances.

    Returns:
        ``(l, M, K)`` kernel matrices.
    """
    ell = lengthscale.unsqueeze(-1) if lengthscale.dim() == 1 else lengthscale
    ell = ell.unsqueeze(-2)  # (l, 1, 1) or (l, 1, d)
    a_s = (a.unsqueeze(0) if a.dim() == 2 else a) / ell
    b_s = (b.unsqueeze(0) if b.dim() == 2 else b) / ell
    sq = (
        (a_s * a_s).sum(-1).unsqueeze(-1)
        + (b_s * b_s).sum(-1).unsqueeze(-2)
        - 2.0 * a_s @ b_s.transpose(-1, -2)
    )
    return outputscale.reshape(-1, 1, 1) * torch.exp(-0.5 * sq.clamp_min(0.0))
