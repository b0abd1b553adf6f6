"""Shared pieces of the centre-of-sets type reducers: rule sorting and switch-point candidates.

Centre-of-sets type reduction with crisp rule outputs ``y_j`` and firing intervals
``[w_lower_j, w_upper_j]`` (paper eq 21-22) looks for the extremes of the weighted average
``f(w) = sum_j w_j y_j / sum_j w_j`` over the box of weights. With the rules sorted so that ``y``
ascends, the minimum is attained by a *switch point* ``k`` in ``0..R``: the first ``k`` rules take
their upper weight and the others their lower weight; the maximum by the mirror image (first ``k``
lower, the rest upper). Every reducer in this package searches over these ``R + 1`` candidates.

Conventions shared by all reducers:

* A candidate whose denominator is zero (every weight it uses is 0, which needs all lower weights
  to be 0) is not admissible and is never selected.
* When nothing fires (every upper weight of a sample is 0) the weighted average is undefined; the
  documented fallback is the unweighted mean of the rule outputs, obtained by replacing that
  sample's weights with ones, so ``y_l = y_r = mean_j y_j`` and no NaN appears.
"""

import torch
from torch import Tensor

__all__ = [
    "admissible_range",
    "settle_left",
    "sort_rules",
    "switch_point_candidates",
    "vertex_average",
]


def sort_rules(y: Tensor, w_lower: Tensor, w_upper: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Broadcasts the inputs, applies the nothing-fires fallback and sorts rules by output.

    Args:
        y: ``(*batch, R)`` crisp rule outputs.
        w_lower: lower firing strengths, broadcastable with ``y``.
        w_upper: upper firing strengths, broadcastable with ``y``.

    Returns:
        ``(y_sorted, w_lower_sorted, w_upper_sorted)``, each ``(*batch, R)``, ``y`` ascending.
    """
    y, w_lower, w_upper = torch.broadcast_tensors(y, w_lower, w_upper)
    # no data-dependent branch (the torch.export formats trace this): rows that fire keep theirs
    fires = (w_upper > 0).any(dim=-1, keepdim=True)
    w_lower = torch.where(fires, w_lower, 1.0)
    w_upper = torch.where(fires, w_upper, 1.0)
    y_sorted, order = torch.sort(y, dim=-1)
    return y_sorted, w_lower.gather(-1, order), w_upper.gather(-1, order)


def _prefix_suffix_matrix(n_rules: int, like: Tensor) -> Tensor:
    """``(2R, 2(R + 1))`` 0/1 matrix ``[[L, U], [U, L]]`` with ``L[i, k] = i < k``, ``U = 1 - L``.

    ``[a, b] @ [[L, U], [U, L]] = [a L + b U, b L + a U]``: for every switch point ``k``, the sum of
    ``a`` over the rules before ``k`` plus ``b`` over the rest, and the mirror image.
    """
    index = torch.arange(n_rules, device=like.device)
    switch = torch.arange(n_rules + 1, device=like.device)
    before = (index.unsqueeze(-1) < switch).to(like.dtype)
    after = 1.0 - before
    return torch.cat([torch.cat([before, after], -1), torch.cat([after, before], -1)], 0)


def switch_point_candidates(
    y_sorted: Tensor, w_lower: Tensor, w_upper: Tensor
) -> tuple[Tensor, Tensor]:
    """Left and right endpoint candidates for every switch point ``k = 0..R`` (eq 21-22).

    All numerators and denominators come from one matrix product with a 0/1 prefix/suffix matrix
    (no cumulative sums, flips or totals minus prefixes): each is a sum of exactly the terms its
    vertex uses, so a denominator is a sum of non-negative numbers, exactly zero only when every
    weight it uses is zero, and a candidate carries a relative error of a few ``R * eps`` whatever
    the magnitude of the other rules' weights. (On a GPU, keep TF32 matmuls off for float32
    inputs, ``torch.backends.cuda.matmul.allow_tf32 = False``, the default: TF32 would round the
    sums to about 1e-3.)

    Args:
        y_sorted: ``(*batch, R)`` rule outputs in ascending order.
        w_lower: ``(*batch, R)`` lower weights in the same order.
        w_upper: ``(*batch, R)`` upper weights in the same order.

    Returns:
        ``(candidates, admissible)``, each ``(*batch, 2, R + 1)``: row 0 holds the left candidates
        (first ``k`` rules at their upper weight), row 1 the right candidates (first ``k`` at their
        lower weight); ``admissible`` is False where the denominator is zero, and there the
        candidate is 0 (finite, so that masking it costs no NaN in the backward pass).
    """
    n_rules = y_sorted.shape[-1]
    terms = torch.cat([w_upper * y_sorted, w_lower * y_sorted, w_upper, w_lower], dim=-1)
    terms = terms.reshape(y_sorted.shape[:-1] + (2, 2 * n_rules))
    sums = torch.matmul(terms, _prefix_suffix_matrix(n_rules, y_sorted))
    sums = sums.reshape(y_sorted.shape[:-1] + (2, 2, n_rules + 1))
    numerator, denominator = sums[..., 0, :, :], sums[..., 1, :, :]
    admissible = denominator > 0
    return numerator / torch.where(admissible, denominator, 1.0), admissible


def admissible_range(w_lower: Tensor, w_upper: Tensor) -> tuple[Tensor, Tensor]:
    """Smallest and largest left switch point with a non-zero denominator.

    The left candidate ``k`` uses the upper weights of rules ``< k`` and the lower weights of rules
    ``>= k``; its denominator vanishes only if every lower weight is zero and no rule before ``k``
    fires. Iterative reducers clamp their switch points into this range, so rounding in a
    comparison can never land them on an empty denominator.

    Args:
        w_lower: ``(*batch, R)`` lower weights, sorted with the rule outputs.
        w_upper: ``(*batch, R)`` upper weights in the same order.

    Returns:
        ``(k_min, k_max)``, int64 tensors of shape ``(*batch, 1)``.
    """
    n_rules = w_upper.shape[-1]
    any_lower = (w_lower > 0).any(dim=-1, keepdim=True)
    first_firing = (w_upper > 0).to(torch.int64).argmax(dim=-1, keepdim=True)
    k_min = torch.where(any_lower, torch.zeros_like(first_firing), first_firing + 1)
    return k_min, torch.full_like(k_min, n_rules)


def vertex_average(y_sorted: Tensor, w_lower: Tensor, w_upper: Tensor, k: Tensor) -> Tensor:
    """Weighted average at the left switch point ``k`` by direct summation.

    Args:
        y_sorted: ``(*batch, R)`` rule outputs in ascending order.
        w_lower: ``(*batch, R)`` lower weights in the same order.
        w_upper: ``(*batch, R)`` upper weights in the same order.
        k: ``(*batch, 1)`` int64 switch points, each with a non-zero denominator.

    Returns:
        ``(*batch, 1)`` averages, rules ``< k`` at the upper weight and the rest at the lower one.
    """
    index = torch.arange(y_sorted.shape[-1], device=y_sorted.device)
    weights = torch.where(index < k, w_upper, w_lower)
    return (weights * y_sorted).sum(-1, keepdim=True) / weights.sum(-1, keepdim=True)


def _near_tie_candidates(
    y_sorted: Tensor,
    w_lower: Tensor,
    w_upper: Tensor,
    y_prime: Tensor,
    k_min: Tensor,
    k_max: Tensor,
) -> tuple[Tensor, Tensor]:
    """Lowest left candidate over the switch points between the rules within rounding of ``y'``.

    Returns ``(k, average)``, each ``(*batch, 1)``.
    """
    n_rules = y_sorted.shape[-1]
    one = torch.ones((), dtype=y_sorted.dtype, device=y_sorted.device)
    eps = torch.nextafter(one, 2 * one) - one  # torch.finfo is not scriptable
    band = 4 * n_rules * eps * y_sorted.abs().amax(-1, keepdim=True)
    low = torch.searchsorted(y_sorted, y_prime - band, right=False)
    high = torch.searchsorted(y_sorted, y_prime + band, right=True)
    low = torch.maximum(torch.minimum(low, k_max), k_min)
    high = torch.maximum(torch.minimum(high, k_max), k_min)
    best_k = low
    best = vertex_average(y_sorted, w_lower, w_upper, low)
    for offset in range(1, int((high - low).max()) + 1):
        candidate = torch.minimum(low + offset, high)
        value = vertex_average(y_sorted, w_lower, w_upper, candidate)
        lower = value < best
        best_k = torch.where(lower, candidate, best_k)
        best = torch.where(lower, value, best)
    return best_k, best


def settle_left(
    y_sorted: Tensor, w_lower: Tensor, w_upper: Tensor, k: Tensor, k_min: Tensor, k_max: Tensor
) -> Tensor:
    """Left endpoint by KM steps from switch point ``k``, each kept only if it lowers the average.

    The KM stopping test ``y_(k-1) <= y' < y_k`` is fooled where ``y'`` lies within rounding of a
    rule's output: one rule outweighing the others by 1e14 puts ``y'`` within an ulp of that
    rule's output, and the test then accepts a switch point whose average is far from the minimum.
    Here every average comes from direct summation, a step is taken only where it lowers the
    average (so nothing oscillates), and at the fixed point the switch points between the rules
    within ``4 R eps max|y|`` of ``y'`` are evaluated directly; as the left candidates fall and then
    rise with the switch point, the descent ends at the true minimum.

    Args:
        y_sorted: ``(*batch, R)`` rule outputs in ascending order.
        w_lower: ``(*batch, R)`` lower weights in the same order.
        w_upper: ``(*batch, R)`` upper weights in the same order.
        k: ``(*batch, 1)`` admissible starting switch points.
        k_min: ``(*batch, 1)`` smallest, ``k_max`` largest admissible switch point.

    Returns:
        ``(*batch,)`` left endpoints.
    """
    y_prime = vertex_average(y_sorted, w_lower, w_upper, k)
    n_rules = y_sorted.shape[-1]
    for _ in range((n_rules + 1) * (n_rules + 1) + 1):  # each sample's y' only ever falls
        k_next = torch.searchsorted(y_sorted, y_prime, right=True)
        k_next = torch.maximum(torch.minimum(k_next, k_max), k_min)
        y_next = vertex_average(y_sorted, w_lower, w_upper, k_next)
        lower = y_next < y_prime
        if not bool(lower.any()):
            k_next, y_next = _near_tie_candidates(y_sorted, w_lower, w_upper, y_prime, k_min, k_max)
            lower = y_next < y_prime
            if not bool(lower.any()):
                break
        k = torch.where(lower, k_next, k)
        y_prime = torch.where(lower, y_next, y_prime)
    return y_prime.squeeze(-1)
