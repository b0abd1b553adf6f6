"""Soft (smooth, differentiable) centre-of-sets type reduction, TorchScript-compatible.

The exact endpoints are ``y_l = min_k c_l(k)`` and ``y_r = max_k c_r(k)`` over the ``K <= R + 1``
admissible switch-point candidates (see ``reduce_exact``). The soft reducer replaces the hard
min/max by Boltzmann averages at temperature ``tau > 0``::

    y_l_soft = sum_k softmax(-c_l / tau)_k c_l(k),    y_r_soft = sum_k softmax(c_r / tau)_k c_r(k)

which are smooth in ``y``, the weights and ``tau``.

Bound (proved in the docstring of :func:`reduce_soft`, checked in the tests)::

    0 <= y_l_soft - y_l <= tau * log(K),      0 <= y_r - y_r_soft <= tau * log(K),

with ``K <= R + 1``, so both endpoints, and the crisp output (eq 23), are within
``tau * log(R + 1)`` of the exact ones and converge to them as ``tau -> 0``. ``tau`` has the units
of ``y``. Each soft endpoint is an average of candidates, so it stays inside the exact interval
``[y_l, y_r]``; for an interval narrower than ``2 tau log(K)`` the two soft endpoints may cross.
"""

import torch
from torch import Tensor

from ._switch_points import sort_rules, switch_point_candidates

__all__ = ["reduce_soft"]


def reduce_soft(
    y: Tensor, w_lower: Tensor, w_upper: Tensor, temperature: Tensor
) -> tuple[Tensor, Tensor]:
    """Smooth endpoints of the type-reduced interval at a given temperature.

    Proof of the bound: let ``p = softmax(-c / tau)`` over the ``K`` admissible candidates ``c``
    and ``m = min c``. Writing ``c_k = -tau log p_k - tau log Z`` gives
    ``sum_k p_k c_k = -tau log Z + tau H(p)`` with the entropy ``H(p) <= log K``, and
    ``-tau log Z <= m`` because ``Z >= exp(-m / tau)``; hence ``m <= sum_k p_k c_k <= m + tau
    log K`` (the lower bound holds because it is an average of values ``>= m``). The right
    endpoint is the mirror image.

    This core does no validation; :func:`torch_it2pf.type_reduction.karnik_mendel` checks its
    inputs and then calls it.

    Args:
        y: ``(*batch, R)`` crisp rule outputs.
        w_lower: ``(*batch, R)`` lower firing strengths (broadcastable with ``y``), ``>= 0``.
        w_upper: ``(*batch, R)`` upper firing strengths (broadcastable with ``y``),
            ``>= w_lower``.
        temperature: positive temperature, a 0-d tensor or one broadcastable to ``(*batch,)``,
            in the units of ``y``.

    Returns:
        ``(y_l, y_r)``, each of shape ``(*batch,)``.
    """
    y_sorted, lower, upper = sort_rules(y, w_lower, w_upper)
    candidates, admissible = switch_point_candidates(y_sorted, lower, upper)
    sign = torch.tensor([-1.0, 1.0], dtype=candidates.dtype, device=candidates.device)
    scale = sign.unsqueeze(-1) / temperature.unsqueeze(-1).unsqueeze(-1)
    logits = torch.where(admissible, candidates * scale, float("-inf"))
    endpoints = (torch.softmax(logits, dim=-1) * candidates).sum(-1)
    return endpoints[..., 0], endpoints[..., 1]
