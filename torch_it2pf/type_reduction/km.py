"""Iterative Karnik-Mendel centre-of-sets type reduction, vectorised over the batch.

Karnik and Mendel (2001) find the switch point of eq 21-22 by a fixed-point iteration: start from
the average with mid-interval weights, put the rules whose output lies at or below the current
average at their upper weight and the others at their lower weight, recompute, and stop when the
switch point no longer moves. The iteration is monotone and converges in at most ``R`` steps to the
exact endpoint in exact arithmetic; in floating point its stopping test is fooled where the average
lies within rounding of a rule's output, so the steps are taken by
:func:`~torch_it2pf.type_reduction._switch_points.settle_left`, which keeps a step only where it
lowers the average and checks the near-ties at the end. Every sample of the batch iterates in
lock-step until none moves; the right endpoint is the left endpoint of the negated outputs,
``y_r(y) = -y_l(-y)``.
"""

import torch
from torch import Tensor

from ._switch_points import admissible_range, settle_left, sort_rules

__all__ = ["reduce_km"]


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
    k = torch.searchsorted(y_sorted, y_prime, right=True)
    k = torch.maximum(torch.minimum(k, k_max), k_min)
    return settle_left(y_sorted, w_lower, w_upper, k, k_min, k_max)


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
