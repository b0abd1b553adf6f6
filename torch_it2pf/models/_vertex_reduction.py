"""Exact centre-of-sets type reduction (eq 21-22) by enumerating the firing box's vertices.

The extremes of ``f(w) = sum_j w_j y_j / sum_j w_j`` over ``w_lower <= w <= w_upper`` lie at
vertices of the box (``f`` is monotone in each ``w_j`` with the others fixed). For the few rules of
a fitted model (``R <= 8``, at most 256 vertices) evaluating ``f`` at all ``2^R`` vertices at once
is two small matrix products with a constant 0/1 matrix (numerators, denominators): no sort,
no gather, no switch-point bookkeeping, so at batch 1 it takes less time than
:func:`~torch_it2pf.type_reduction.reduce_exact` (``benchmarks/streaming.py``, breakdown
section). Its work grows as ``rows * 2^R`` while the sort-based reducer's grows as
``rows * R log R``: measured at float64, p = 3, one thread, the two break even near
``rows * 2^R = 4096`` (R = 4 at 256 rows, R = 8 at 16 rows; at R = 8 and 4096 rows vertices are
48x slower), so the exporter enumerates only up to :data:`VERTEX_BUDGET`. Same conventions: a
vertex with a zero denominator is not admissible, and when nothing fires (every upper weight 0)
the weights become ones (the unweighted mean of the rule outputs).

In float64 the inadmissible vertices cost no operation: the zeros of ``S`` in the upper-weight
rows are :data:`VERTEX_DELTA` ``= 2^-511`` (the last vertex, every rule at its upper weight,
has ones there), so a vertex whose chosen weights are all 0 evaluates to the last vertex's value
(its sums scaled by ``2^-511``) and an admissible vertex's sums are unchanged to rounding while
they exceed about ``2^-455`` (1e-137). The stand-in needs the largest upper weight above about
1e-154 (a fitted model's firing strengths are far above both).
"""

import torch
from torch import Tensor

__all__ = ["MAX_VERTEX_RULES", "VERTEX_BUDGET", "VERTEX_DELTA", "reduce_vertices", "vertex_matrix"]

#: Largest rule count for which the exporter reduces by vertex enumeration.
MAX_VERTEX_RULES = 8

#: Largest ``rows * 2^R`` for which vertex enumeration is used (the measured break-even).
VERTEX_BUDGET = 4096

#: The float64 stand-in for the inadmissible vertices (module docstring).
VERTEX_DELTA = 2.0**-511


def vertex_matrix(n_rules: int, dtype: torch.dtype) -> Tensor:
    """``(2 R, 2^R)`` matrix ``S = [1 - V^T; V^T]``, ``V_vj`` bit ``j`` of ``v``: vertex ``v``
    takes rule ``j`` at its upper weight where the bit is set, so ``[w_lower, w_upper] S`` are
    the weight sums of all vertices (each a sum of the chosen weights). In float64 the zeros of
    the rows ``V^T`` are :data:`VERTEX_DELTA` (module docstring)."""
    if not 1 <= n_rules <= MAX_VERTEX_RULES:
        raise ValueError(f"vertex enumeration needs 1 <= R <= {MAX_VERTEX_RULES}, got {n_rules}")
    codes = torch.arange(2**n_rules).unsqueeze(-1)
    bits = ((codes >> torch.arange(n_rules)) & 1).to(dtype)  # (2^R, R)
    if dtype == torch.float64:
        upper = torch.where(bits > 0, bits, VERTEX_DELTA)
        return torch.cat([1 - bits, upper], -1).transpose(0, 1).contiguous()
    return torch.cat([1 - bits, bits], -1).transpose(0, 1).contiguous()


def reduce_vertices(
    y: Tensor, w_lower: Tensor, w_upper: Tensor, vertices: Tensor
) -> tuple[Tensor, Tensor]:
    """Endpoints ``(y_l, y_r)`` of the type-reduced interval, each ``(*batch,)`` (eq 21-22).

    Args:
        y: ``(*batch, R)`` crisp rule outputs.
        w_lower: ``(*batch, R)`` lower firing strengths, broadcastable with ``y``, ``>= 0``.
        w_upper: ``(*batch, R)`` upper firing strengths, the shape of ``w_lower``,
            ``>= w_lower``.
        vertices: ``(2 R, 2^R)`` from :func:`vertex_matrix`.
    """
    # nothing fires (every w_upper, so every w_lower, is 0): the weights become ones
    fires = (w_upper > 0).any(-1, keepdim=True)
    weights = torch.where(fires, torch.cat([w_lower, w_upper], -1), 1.0)  # (*batch, 2 R)
    numerator = (torch.cat([y, y], -1) * weights) @ vertices  # (*batch, 2^R)
    denominator = weights @ vertices
    if vertices.dtype == torch.float64:  # the inadmissible vertices are the last one already
        average = numerator / denominator
    else:
        # the last vertex (every rule at its upper weight) is admissible whenever a rule
        # fires: it stands in for the vertices with a zero denominator, which are not
        admissible = denominator > 0
        average = numerator / torch.where(admissible, denominator, 1.0)
        last = average.narrow(-1, vertices.size(-1) - 1, 1)
        average = torch.where(admissible, average, last)
    # amin and amax: faster than aminmax here (about 6 against 9 us on (1, 3, 256) float64)
    return average.amin(-1), average.amax(-1)
