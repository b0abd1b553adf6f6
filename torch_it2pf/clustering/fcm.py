"""Fuzzy c-means clustering of z-scored inputs (paper eq 1-6).

Alternating optimisation of the eq-1 objective ``J = sum_i sum_j w_ij^chi ||z_i - c_j||^2`` under
eq 2 (``sum_j w_ij = 1``): memberships from the centres by eq 6 (:func:`fcm_membership`), then
centres from the memberships by eq 5, ``c_j = sum_i w_ij^chi z_i / sum_i w_ij^chi`` (eq 5 with
``z_i = (x_i - mu_x) / sigma_x`` already applied). Each half-step minimises J over one block of
variables, so J never increases.
"""

from typing import NamedTuple

import torch
from torch import Tensor

from torch_it2pf._validation import check_finite

from ._checks import check_samples

__all__ = ["FCMResult", "fuzzy_c_means"]


class FCMResult(NamedTuple):
    """Result of :func:`fuzzy_c_means`.

    Attributes:
        centers: final centres ``c_j``, shape ``(l, n)``.
        memberships: ``fcm_membership(z, centers, chi)``, shape ``(N, l)``.
        objective: eq-1 objective after each iteration's centre update, shape ``(n_iter,)``.
        n_iter: number of iterations run.
    """

    centers: Tensor
    memberships: Tensor
    objective: Tensor
    n_iter: int


def _sq_distances(z: Tensor, centers: Tensor) -> Tensor:
    """``(N, l)`` squared distances of the samples to the centres (as in
    :func:`~torch_it2pf.clustering.fcm_grades`)."""
    # summed column by column: the numbers of ``(z[:, None] - c).square().sum(-1)`` without its
    # (N, l, n) temporaries (measured 5x faster at N = 1e5, l = 8, n = 3)
    sq_dist = (z[:, :1] - centers[:, 0]).square_()
    for k in range(1, z.shape[1]):
        sq_dist += (z[:, k : k + 1] - centers[:, k]).square_()
    return sq_dist


def _grades(sq_dist: Tensor, chi: float) -> Tensor:
    """Eq 6 from ``(N, l)`` squared distances: the operations of
    :func:`~torch_it2pf.clustering.fcm_grades`, so the same numbers."""
    tiny = torch.finfo(sq_dist.dtype).tiny
    return torch.softmax(torch.log(sq_dist.clamp_min(tiny)) * (-1.0 / (chi - 1.0)), dim=-1)


def fuzzy_c_means(
    z: Tensor,
    n_clusters: int,
    *,
    chi: float = 2.0,
    max_iter: int = 300,
    tol: float = 1e-6,
    init: Tensor | None = None,
    seed: int = 0,
) -> FCMResult:
    """Fuzzy c-means on z-scored samples (eq 1-6).

    Iteration k computes memberships from the centres (eq 6), new centres from the memberships
    (eq 5), and records ``J(memberships_k, centers_k)`` (eq 1); it stops once no centre moves by
    more than ``tol`` (max-norm, in z units) or after ``max_iter`` iterations.

    Args:
        z: z-scored samples, shape ``(N, n)``.
        n_clusters: number of clusters ``l``, ``1 <= l <= N``.
        chi: fuzzy partition exponent, ``chi > 1`` (paper: 2).
        max_iter: maximum number of iterations, ``>= 1``.
        tol: convergence threshold on the centre update, ``>= 0``.
        init: initial centres, shape ``(l, n)``, for reproducible comparisons. Default: ``l``
            distinct samples drawn with ``torch.Generator().manual_seed(seed)``.
        seed: seed of the default initialisation.

    Returns:
        :class:`FCMResult` with centres, memberships, per-iteration objective and iteration count.

    Raises:
        ValueError: on a wrong shape, NaN/inf, ``n_clusters`` outside ``[1, N]``, ``chi <= 1``,
            or bad ``max_iter``/``tol``/``init``.
    """
    check_samples("z", z)
    n_samples, n_dims = z.shape
    if not 1 <= n_clusters <= n_samples:
        raise ValueError(f"n_clusters must be in [1, N={n_samples}], got {n_clusters}")
    if not chi > 1.0:
        raise ValueError(f"chi must be > 1, got {chi}")
    if max_iter < 1 or not tol >= 0:
        raise ValueError(f"need max_iter >= 1 and tol >= 0, got max_iter={max_iter}, tol={tol}")
    if init is None:
        generator = torch.Generator().manual_seed(seed)
        pick = torch.randperm(n_samples, generator=generator)[:n_clusters].to(z.device)
        centers = z[pick].clone()
    else:
        check_finite(init, "init")
        if init.shape != (n_clusters, n_dims):
            raise ValueError(
                f"init must have shape ({n_clusters}, {n_dims}), got {tuple(init.shape)}"
            )
        centers = init.to(dtype=z.dtype, device=z.device).clone()
    objective = []
    # the distances to the new centres serve the objective and the next memberships alike
    sq_dist = _sq_distances(z, centers)
    for _ in range(max_iter):
        weights = _grades(sq_dist, chi).pow(chi)
        new_centers = (weights.T @ z) / weights.sum(0).unsqueeze(-1)
        sq_dist = _sq_distances(z, new_centers)
        objective.append((weights * sq_dist).sum())
        shift = float((new_centers - centers).abs().max())
        centers = new_centers
        if shift <= tol:
            break
    return FCMResult(
        centers=centers,
        memberships=_grades(sq_dist, chi),
        objective=torch.stack(objective),
        n_iter=len(objective),
    )
