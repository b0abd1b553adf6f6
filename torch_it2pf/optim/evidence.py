"""The RLS prior scale of each rule by maximum evidence (type-II maximum likelihood).

Without forgetting, rule j's RLS estimate is weighted ridge regression (:mod:`._rls_core`): the
posterior mean of the Bayesian linear model ``y_k = h_k^T z + e`` with ``e ~ N(0, sigma_k^2 / w)``
(the rule's grades ``w`` temper each sample) and the prior ``h_k ~ N(0, delta sigma_k^2 I)``,
whose covariance ``delta I`` is the RLS's ``P0``. :func:`evidence_prior_scale` chooses ``delta``
per rule where the marginal likelihood of the rule's data is largest, each output's noise
variance profiled out. With ``S = Z^T W Z = U diag(lambda) U^T``, ``c_k = U^T Z^T W y_k`` and
``n = sum_t w_t``, the log evidence is, up to a constant,

    ``L(delta) = -n/2 sum_k log Q_k(delta) - p/2 sum_i log(1 + delta lambda_i)``,
    ``Q_k(delta) = y_k^T W y_k - sum_i c_ki^2 delta / (1 + delta lambda_i)``,

evaluated on a log-spaced grid (one eigendecomposition per rule). Few data, or data that the
features explain poorly, give a small ``delta``: the consequents shrink towards 0, the training
mean of the z-scored outputs.
"""

import math

import torch
from torch import Tensor

__all__ = ["evidence_prior_scale", "log_evidence"]


def _moments(zs: Tensor, ys: Tensor, ws: Tensor, block: int = 4096):
    """``S (l, D, D)``, ``Z^T W Y (l, D, p)``, ``Y^T W Y`` diagonal ``(l, p)``, ``n (l,)``."""
    n_rules, width, outputs = ws.shape[1], zs.shape[1], ys.shape[1]
    gram = zs.new_zeros(n_rules, width, width)
    cross = zs.new_zeros(n_rules, width, outputs)
    for start in range(0, zs.shape[0], block):
        z, y, w = zs[start : start + block], ys[start : start + block], ws[start : start + block]
        weighted = w.transpose(0, 1).unsqueeze(-1) * z  # (l, C, D)
        gram += weighted.transpose(1, 2) @ z
        cross += weighted.transpose(1, 2) @ y
    return gram, cross, ws.transpose(0, 1) @ ys.square(), ws.sum(0)


def log_evidence(zs: Tensor, ys: Tensor, ws: Tensor, deltas: Tensor) -> Tensor:
    """``L(delta)`` of the module docstring for each rule and each prior scale.

    Args:
        zs: regressors ``(N, D)``; ys: targets ``(N, p)``; ws: grades ``(N, l)`` in ``[0, 1]``.
        deltas: prior scales ``(G,)``, ``> 0``.

    Returns:
        ``(l, G)``, up to a constant per rule.
    """
    gram, cross, energy, count = _moments(zs, ys, ws)
    eigenvalues, vectors = torch.linalg.eigh(gram)
    eigenvalues = eigenvalues.clamp_min(0.0)  # rounding below 0 on a semi-definite S
    projected = (vectors.transpose(1, 2) @ cross).square()  # c^2, (l, D, p)
    shrink = deltas / (1.0 + deltas * eigenvalues.unsqueeze(-1))  # (l, D, G)
    explained = torch.einsum("ldp,ldg->lpg", projected, shrink)
    residual = (energy.unsqueeze(-1) - explained).clamp_min(torch.finfo(zs.dtype).tiny)
    log_det = torch.log1p(deltas * eigenvalues.unsqueeze(-1)).sum(1)  # (l, G)
    return -0.5 * count.unsqueeze(-1) * residual.log().sum(1) - 0.5 * ys.shape[1] * log_det


def evidence_prior_scale(
    zs: Tensor, ys: Tensor, ws: Tensor, upper: float, *, decades: float = 4.0, points: int = 41
) -> Tensor:
    """The prior scale ``delta (l,)`` of largest evidence, on a grid from ``upper`` down.

    Args:
        zs, ys, ws: as :func:`log_evidence`.
        upper: the largest scale (the configured ``rls_delta``: so the RLS trace bound, a multiple
            of ``upper``, holds from the start).
        decades: the grid spans ``[upper 10^-decades, upper]``.
        points: grid points, log-spaced.

    Returns:
        ``(l,)`` in the data's dtype.
    """
    if not upper > 0.0 or not decades > 0.0 or points < 2:
        raise ValueError(
            f"need upper > 0, decades > 0, points >= 2; got {upper}, {decades}, {points}"
        )
    grid = torch.logspace(
        math.log10(upper) - decades, math.log10(upper), points, dtype=zs.dtype, device=zs.device
    )
    with torch.no_grad():
        best = log_evidence(zs, ys, ws, grid).argmax(-1)
    return grid[best]
