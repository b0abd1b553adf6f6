"""The polynomial regressor ``Z_i`` of eq 11 with all blocks in one batched product.

:func:`~torch_it2pf.polynomial.polynomial_regressor_core` builds each block ``<z, alpha>`` (eq 9-10)
separately (powers, flip, broadcast product, sum, for ``alpha = a, v, z`` in turn). Entry
``(p, g)`` of a block is ``sum_e alpha_p^e z_g^(d-1-e)``, i.e. the ``(p, g)`` entry of
``A_alpha Z^T`` with ``A_alpha[p, e] = alpha_p^e`` and ``Z[g, e] = z_g^(d-1-e)``; stacking the
``alpha`` of every block gives all of them from one batched matrix product: 14 tensor operations
instead of 35 for the paper's three blocks at d = 2, which is what counts at batch 1 (the exported
step's case). Same layout: block ``b`` in columns ``b n^2 .. (b + 1) n^2 - 1``, entry ``(p, g)``
at ``p n + g``, then the bias column.
"""

import torch
from torch import Tensor

__all__ = ["fused_polynomial_regressor"]


def _powers(x: Tensor, degree: int) -> Tensor:
    """``(*batch, n, d)`` powers ``x^0 .. x^(d-1)`` by repeated products."""
    powers = [torch.ones_like(x)]
    for _ in range(degree - 1):
        powers.append(powers[-1] * x)
    return torch.stack(powers, dim=-1)


def fused_polynomial_regressor(z: Tensor, v: Tensor, a: Tensor, degree: int, bias: bool,
                               terms: list[str]) -> Tensor:
    """``Z_i`` of eq 11 for the blocks in ``terms`` (TorchScript-compatible, no validation).

    Args:
        z: ``(N, n)`` filtered z-scores.
        v: ``(N, n)`` their velocities.
        a: ``(N, n)`` their accelerations.
        degree: ``d >= 1`` of the polynomial operator.
        bias: append a constant-1 column.
        terms: block names from ``("za", "zv", "zz")`` in output order.

    Returns:
        ``(N, len(terms) n^2 [+ 1])``, equal to ``polynomial_regressor_core`` up to rounding.
    """
    alphas: list[Tensor] = []
    for term in terms:
        if term == "za":
            alphas.append(a)
        elif term == "zv":
            alphas.append(v)
        else:
            alphas.append(z)
    alpha_powers = _powers(torch.stack(alphas, dim=-2), degree)  # (N, K, n, d)
    z_powers = _powers(z, degree).flip(-1).unsqueeze(-3)  # (N, 1, n, d), descending
    blocks = alpha_powers @ z_powers.transpose(-1, -2)  # (N, K, n, n)
    out = blocks.reshape(z.size(0), -1)
    if bias:
        out = torch.cat([out, torch.ones_like(z[:, :1])], dim=-1)
    return out
