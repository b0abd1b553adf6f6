"""Exact centre-of-sets type reduction (eq 21-22) by enumerating the firing box's vertices.

The extremes of ``f(w) = sum_j w_j y_j / sum_j w_j`` over ``w_lower <= w <= w_upper`` lie at
vertices of the box (``f`` is monotone in each ``w_j`` with the others fixed). For the few rules of
a fitted model (``R <= 8``, at most 256 vertices) evaluating ``f`` at all ``2^R`` vertices at once
is one small matrix product with a constant 0/1 matrix: no sort, no gather, no switch-point
bookkeeping, so at batch 1 it takes less time than
:func:`~torch_it2pf.type_reduction.reduce_exact` (``benchmarks/streaming.py``, breakdown
section). Its work grows as ``rows * 2^R`` while the sort-based reducer's grows as
``rows * R log R``: measured at float64, p = 3, one thread, the two break even near
``rows * 2^R = 4096`` (R = 4 at 256 rows, R = 8 at 16 rows; at R = 8 and 4096 rows vertices are
48x slower), so the exporter enumerates only up to :data:`VERTEX_BUDGET`. Same conventions: a
vertex with a zero denominator is not admissible, and when nothing fires (every upper weight 0)
the weights become ones (the unweighted mean of the rule outputs).
"""

import torch
from torch import Tensor

__all__ = ["MAX_VERTEX_RULES", "VERTEX_BUDGET", "reduce_vertices", "vertex_matrix"]

#: Largest rule count for which the exporter reduces by vertex enumeration.
MAX_VERTEX_RULES = 8

#: Largest ``rows * 2^R`` for which vertex enumeration is used (the measured break-even).
VERTEX_BUDGET = 4096


def vertex_matrix(n_rules: int, dtype: torch.dtype) -> Tensor:
    """``(2^R, R)`` 0/1 matrix whose row ``v`` is the binary expansion of ``v``."""
    if not 1 <= n_rules <= MAX_VERTEX_RULES:
        raise ValueError(f"vertex enumeration needs 1 <= R <= {MAX_VERTEX_RULES}, got {n_rules}")
    codes = torch.arange(2**n_rules).unsqueeze(-1)
    return ((codes >> torch.arange(n_rules)) & 1).to(dtype)


def reduce_vertices(y: Tensor, w_lower: Tensor, w_upper: Tensor, vertices: Tensor
                    ) -> tuple[Tensor, Tensor]:
    """Endpoints ``(y_l, y_r)`` of the type-reduced interval, each ``(*batch,)`` (eq 21-22).

    Args:
        y: ``(*batch, R)`` crisp rule outputs.
        w_lower: ``(*batch, R)`` lower firing strengths, broadcastable with ``y``, ``>= 0``.
        w_upper: ``(*batch, R)`` upper firing strengths, broadcastable with ``y``,
            ``>= w_lower``.
        vertices: ``(2^R, R)`` from :func:`vertex_matrix`.
    """
    fires = (w_upper > 0).any(-1, keepdim=True)
    w_lower = torch.where(fires, w_lower, 1.0)
    w_upper = torch.where(fires, w_upper, 1.0)
    weights = w_lower.unsqueeze(-2) + vertices * (w_upper - w_lower).unsqueeze(-2)  # (.., V, R)
    numerator = (weights @ y.unsqueeze(-1)).squeeze(-1)  # (*batch, V)
    denominator = weights.sum(-1)
    admissible = denominator > 0
    average = numerator / torch.where(admissible, denominator, 1.0)
    y_l = torch.where(admissible, average, float("inf")).amin(-1)
    y_r = torch.where(admissible, average, float("-inf")).amax(-1)
    return y_l, y_r
