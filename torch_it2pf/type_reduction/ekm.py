"""Enhanced Karnik-Mendel (EKM) centre-of-sets type reduction, vectorised over the batch.

EKM (Wu and Mendel 2009) changes three things in KM: it starts from the switch points
``round(R / 2.4)`` (left) and ``round(R / 1.7)`` (right), which are close to the answer for typical
rule bases; it tests convergence on the switch point rather than on the average; and it updates
the numerator and denominator incrementally, adding or removing only the rules between the old and
the new switch point. Two safeguards are added to the published algorithm:

* where an incrementally updated denominator drops below ``sqrt(eps)`` times the sum of the upper
  weights (so cancellation may have eaten its digits), the sums are refreshed directly;
* the converged switch point is confirmed by
  :func:`~torch_it2pf.type_reduction._switch_points.settle_left` on directly summed averages
  (weights spanning many orders of magnitude can leave incremental sums, and KM's stopping test
  itself, wrong); the endpoint it returns is a direct sum, free of the incremental rounding drift.

The right endpoint is computed as the left endpoint of the negated outputs; in that mirrored
order the initial right switch point ``round(R / 1.7)`` becomes ``R - round(R / 1.7)``.
"""

import torch
from torch import Tensor

from ._switch_points import admissible_range, settle_left, sort_rules

__all__ = ["reduce_ekm"]


def _sums(y_sorted: Tensor, w_lower: Tensor, w_upper: Tensor, k: Tensor) -> tuple[Tensor, Tensor]:
    """Direct numerator and denominator at left switch point ``k``, each ``(*batch, 1)``."""
    index = torch.arange(y_sorted.shape[-1], device=y_sorted.device)
    weights = torch.where(index < k, w_upper, w_lower)
    return (weights * y_sorted).sum(-1, keepdim=True), weights.sum(-1, keepdim=True)


def ekm_left(y_sorted: Tensor, w_lower: Tensor, w_upper: Tensor, k_start: int) -> Tensor:
    """Left endpoint ``y_l`` by EKM on rules sorted by ascending output.

    Args:
        y_sorted: ``(*batch, R)`` ascending rule outputs (contiguous).
        w_lower: ``(*batch, R)`` lower weights in the same order.
        w_upper: ``(*batch, R)`` upper weights in the same order, firing somewhere in each row.
        k_start: initial switch point (number of rules at their upper weight).

    Returns:
        ``(*batch,)`` left endpoints.
    """
    n_rules = y_sorted.shape[-1]
    index = torch.arange(n_rules, device=y_sorted.device)
    k_min, k_max = admissible_range(w_lower, w_upper)
    k = torch.maximum(torch.minimum(torch.full_like(k_min, k_start), k_max), k_min)
    numerator, denominator = _sums(y_sorted, w_lower, w_upper, k)
    one = torch.ones((), dtype=y_sorted.dtype, device=y_sorted.device)
    eps = torch.nextafter(one, 2 * one) - one  # torch.finfo is not scriptable
    floor = eps.sqrt() * w_upper.sum(-1, keepdim=True)
    width = w_upper - w_lower
    for _ in range(n_rules + 1):
        y_prime = numerator / denominator
        k_next = torch.searchsorted(y_sorted, y_prime, right=True)
        k_next = torch.maximum(torch.minimum(k_next, k_max), k_min)
        if bool(torch.equal(k_next, k)):
            break
        sign = torch.sign(k_next - k).to(y_sorted.dtype)
        band = (index >= torch.minimum(k, k_next)) & (index < torch.maximum(k, k_next))
        moved = torch.where(band, width, 0.0)
        numerator = numerator + sign * (moved * y_sorted).sum(-1, keepdim=True)
        denominator = denominator + sign * moved.sum(-1, keepdim=True)
        k = k_next
        stale = denominator < floor
        if bool(stale.any()):
            fresh_numerator, fresh_denominator = _sums(y_sorted, w_lower, w_upper, k)
            numerator = torch.where(stale, fresh_numerator, numerator)
            denominator = torch.where(stale, fresh_denominator, denominator)
    return settle_left(y_sorted, w_lower, w_upper, k, k_min, k_max)


def reduce_ekm(y: Tensor, w_lower: Tensor, w_upper: Tensor) -> tuple[Tensor, Tensor]:
    """Endpoints of the type-reduced interval by the enhanced Karnik-Mendel algorithm (eq 21-22).

    Same conventions as :func:`reduce_exact` (zero-denominator switch points excluded, unweighted
    mean when nothing fires) and the same result up to rounding. No validation; use
    :func:`torch_it2pf.type_reduction.karnik_mendel` for checked input.

    Args:
        y: ``(*batch, R)`` crisp rule outputs.
        w_lower: ``(*batch, R)`` lower firing strengths (broadcastable with ``y``), ``>= 0``.
        w_upper: ``(*batch, R)`` upper firing strengths (broadcastable with ``y``),
            ``>= w_lower``.

    Returns:
        ``(y_l, y_r)``, each of shape ``(*batch,)``.
    """
    y_sorted, lower, upper = sort_rules(y, w_lower, w_upper)
    n_rules = y_sorted.shape[-1]
    y_l = ekm_left(y_sorted, lower, upper, int(n_rules / 2.4 + 0.5))
    y_r = -ekm_left(
        -y_sorted.flip(-1), lower.flip(-1), upper.flip(-1), n_rules - int(n_rules / 1.7 + 0.5)
    )
    return y_l, y_r
