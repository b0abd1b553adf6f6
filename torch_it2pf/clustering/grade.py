"""Fuzzy c-means membership grade of a point to each rule (paper eq 6, ratio restored).

``w_j(z) = 1 / sum_k (||z - c_j|| / ||z - c_k||)^(2 / (chi - 1))``. Eq 6 as printed drops the ratio
(a typo). Written with squared distances ``d_k`` and ``e = 1 / (chi - 1)`` the grade is
``w_j = d_j^-e / sum_k d_k^-e = softmax_j(-e log d_j)``, which is how it is computed: the softmax
subtracts the largest logit, so nothing overflows, and ``d`` is floored at the dtype's smallest
normal number, so a point exactly on centre j gets ``w_j = 1`` and (up to ``(tiny / d_k)^e``, which
is 0 in practice) 0 elsewhere, with finite gradients on and near the centre.
"""

import torch
from torch import Tensor

from torch_it2pf._validation import check_finite

__all__ = ["fcm_grades", "fcm_grades_from_exponent", "fcm_membership"]


def _smallest_normal(dtype: torch.dtype) -> float:
    """``torch.finfo(dtype).tiny`` in a form TorchScript compiles."""
    if dtype == torch.float64:
        return 2.2250738585072014e-308
    if dtype == torch.float16:
        return 6.103515625e-05
    return 1.1754943508222875e-38  # float32 and bfloat16


def fcm_grades(z: Tensor, centers: Tensor, chi: Tensor) -> Tensor:
    """:func:`fcm_membership` with ``chi`` a 0-d tensor and no validation (eq 6).

    The form the scriptable inference core calls: ``chi`` stays a tensor, so gradients reach it
    when tuning and TorchScript keeps one signature. ``(*batch, n), (l, n) -> (*batch, l)``.
    """
    return fcm_grades_from_exponent(z, centers, -1.0 / (chi - 1.0))


def fcm_grades_from_exponent(z: Tensor, centers: Tensor, exponent: Tensor) -> Tensor:
    """:func:`fcm_grades` with the 0-d ``exponent = -1 / (chi - 1)`` precomputed (eq 6):
    ``softmax_j(exponent log d_j)``, the product and logarithm as one ``xlogy`` (the same
    roundings). ``(*batch, n), (l, n) -> (*batch, l)``."""
    sq_dist = (z.unsqueeze(-2) - centers).square().sum(-1)
    floored = sq_dist.clamp_min(_smallest_normal(sq_dist.dtype))
    return torch.softmax(torch.xlogy(exponent, floored), -1)


def fcm_membership(z: Tensor, centers: Tensor, chi: float = 2.0) -> Tensor:
    """FCM membership grades of points to cluster centres (eq 6). TorchScript-compatible.

    Args:
        z: z-scored points, shape ``(*batch, n)``.
        centers: cluster centres ``c_j``, shape ``(l, n)``, same dtype as ``z``.
        chi: fuzzy partition exponent, ``chi > 1``.

    Returns:
        Grades ``w_j(z)``, shape ``(*batch, l)``: in ``[0, 1]``, each row summing to 1.

    Raises:
        ValueError: (eager mode only) on mismatched shapes or dtypes, NaN/inf, or ``chi <= 1``.
    """
    if not torch.jit.is_scripting():
        _check_membership_args(z, centers, chi)
        return fcm_grades(z, centers, torch.as_tensor(chi, dtype=z.dtype, device=z.device))
    return fcm_grades(z, centers, torch.tensor(chi, dtype=z.dtype, device=z.device))


@torch.jit.unused
def _check_membership_args(z: Tensor, centers: Tensor, chi: float) -> None:
    check_finite(z, "z")
    check_finite(centers, "centers")
    if centers.dim() != 2 or centers.shape[0] < 1:
        raise ValueError(f"centers must have shape (l, n) with l >= 1, got {tuple(centers.shape)}")
    if z.dim() < 1 or z.shape[-1] != centers.shape[1]:
        raise ValueError(
            f"z must have shape (*batch, {centers.shape[1]}) to match centers, got {tuple(z.shape)}"
        )
    if z.dtype != centers.dtype:
        raise ValueError(f"z has dtype {z.dtype} but centers has {centers.dtype}")
    if not chi > 1.0:
        raise ValueError(f"chi must be > 1, got {chi}")
