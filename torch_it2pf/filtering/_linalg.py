"""Symmetrisation and a Cholesky factorisation with dtype-aware jitter that grows on failure."""

import torch
from torch import Tensor

__all__ = ["robust_cholesky", "symmetrize"]

_MAX_TRIES = 10


def symmetrize(a: Tensor) -> Tensor:
    """``(A + A^T) / 2`` over the last two dimensions, shape ``(*batch, k, k)``."""
    return 0.5 * (a + a.transpose(-1, -2))


def robust_cholesky(a: Tensor) -> Tensor:
    """Lower Cholesky factor of a symmetrised covariance, adding jitter where it fails.

    Batch elements whose factorisation fails get ``jitter * I`` added, starting at
    ``eps(dtype) * mean(|diag|)`` and growing tenfold per retry (at most 10 retries); elements
    that factor on the first try are left exact.

    Args:
        a: covariances, shape ``(*batch, k, k)``.

    Returns:
        ``L`` with ``L L^T = A (+ jitter I)``, shape ``(*batch, k, k)``.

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
        "covariance is not positive definite even with jitter "
        f"{float(jitter.max() / 10.0):.3g} * I added; check the noise covariances and initial state"
    )
