"""Exact vectorised centre-of-sets type reduction (paper eq 21-22), TorchScript-compatible.

Instead of iterating on the switch points as Karnik-Mendel does, the rules are sorted once and
prefix/suffix sums give the left and right weighted averages for *every* switch point
``k = 0..R`` at once; the endpoints are the minimum and maximum of these ``R + 1`` candidates.
There is no data-dependent loop, so the cost is a fixed ``O(R log R)`` per sample and the function
compiles with ``torch.jit.script`` unchanged.
"""

import torch
from torch import Tensor

from ._switch_points import sort_rules, switch_point_candidates

__all__ = ["reduce_exact"]


def reduce_exact(y: Tensor, w_lower: Tensor, w_upper: Tensor) -> tuple[Tensor, Tensor]:
    """Exact endpoints of the type-reduced interval by enumerating switch points.

    ``y_l = min_w sum_j w_j y_j / sum_j w_j`` and ``y_r = max_w ...`` over the box
    ``w_lower <= w <= w_upper`` (eq 21-22). Candidates with a zero denominator are excluded; if
    nothing fires the result is the unweighted mean of ``y`` (see ``_switch_points``). The result
    is piecewise smooth: gradients flow through the selected candidate (shared equally between
    exactly tied candidates).

    This core does no validation; :func:`torch_it2pf.type_reduction.karnik_mendel` checks its
    inputs and then calls it.

    Args:
        y: ``(*batch, R)`` crisp rule outputs.
        w_lower: ``(*batch, R)`` lower firing strengths (broadcastable with ``y``), ``>= 0``.
        w_upper: ``(*batch, R)`` upper firing strengths (broadcastable with ``y``),
            ``>= w_lower``.

    Returns:
        ``(y_l, y_r)``, each of shape ``(*batch,)``.
    """
    y_sorted, lower, upper = sort_rules(y, w_lower, w_upper)
    candidates, admissible = switch_point_candidates(y_sorted, lower, upper)
    y_l = torch.where(admissible[..., 0, :], candidates[..., 0, :], float("inf")).amin(-1)
    y_r = torch.where(admissible[..., 1, :], candidates[..., 1, :], float("-inf")).amax(-1)
    return y_l, y_r
