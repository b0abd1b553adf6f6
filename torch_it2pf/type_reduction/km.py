"""Iterative Karnik-Mendel centre-of-sets type reduction, vectorised over the batch.

Karnik and Mendel (2001) find the switch point of eq 21-22 by a fixed-point iteration: start from
the average with mid-interval weights, put the rules whose output lies at or below the current
average at their upper weight and the others at their lower weight, recompute, and stop when the
switch point no longer moves. The iteration is monotone and converges in at most ``R`` steps to the
exact endpoint. Here every sample of the batch iterates in lock-step until none moves; the right
endpoint is the left endpoint of the negated outputs, ``y_r(y) = -y_l(-y)``.
"""

import torch
from torch import Tensor

from ._switch_points import admissible_range, sort_rules, vertex_average

__all__ = ["reduce_km"]


def _switch_point(y_sorted: Tensor, y_prime: Tensor, k_min: Tensor, k_max: Tensor) -> Tensor:
    """Number of rules with ``y <= y_prime``, clamped to the admissible range; ``(*batch, 1)``."""
    k = torch.searchsorted(y_sorted, y_prime, right=True)
    return torch.maximum(torch.minimum(k, k_max), k_min)


def km_left(y_sorted: Tensor, w_lower: Tensor, w_upper: Tensor) -> Tensor:
    """Left endpoint ``y_l`` by the KM iteration on rules sorted by ascending output.

    Args:
        y_sorted: ``(*batch, R)`` ascending rule outputs (contiguous).
        w_lower: ``(*batch, R)`` lower weights in the same order.
        w_upper: ``(*batch, R)`` upper weights in the same order, firing somewhere in each row.

    Returns:
        ``(*batch,)`` left endpoints.
    """
    k_min, k_max = admissible_range(w_lower, w_upper)
    mid = 0.5 * (w_lower + w_upper)
    y_prime = (mid * y_sorted).sum(-1, keepdim=True) / mid.sum(-1, keepdim=True)
    k = _switch_point(y_sorted, y_prime, k_min, k_max)
    y_prime = vertex_average(y_sorted, w_lower, w_upper, k)
    for _ in range(y_sorted.shape[-1]):
        k_next = _switch_point(y_sorted, y_prime, k_min, k_max)
        if bool(torch.equal(k_next, k)):
            break
        k = k_next
        y_prime = vertex_average(y_sorted, w_lower, w_upper, k)
    return y_prime.squeeze(-1)


def reduce_km(y: Tensor, w_lower: Tensor, w_upper: Tensor) -> tuple[Tensor, Tensor]:
    """Endpoints of the type-reduced interval by the Karnik-Mendel iteration (eq 21-22).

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
    y_l = km_left(y_sorted, lower, upper)
    y_r = -km_left(-y_sorted.flip(-1), lower.flip(-1), upper.flip(-1))
    return y_l, y_r
