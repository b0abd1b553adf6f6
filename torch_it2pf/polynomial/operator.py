"""The polynomial operator ``<z, alpha>`` of the GP-IT2PFL consequents (paper eq 9-10).

For ``z, alpha in R^n`` and degree ``d >= 1`` the operator is the ``n x n`` array

    <z, alpha>[p, g] = sum_{q=1..d} z_g^(d-q) * alpha_p^(q-1),

(a homogeneous polynomial of degree ``d - 1`` in ``z_g`` and ``alpha_p``). Eq 9 stacks it as
``col_p {<z, alpha_p>}``: block ``p`` (for ``alpha_p``) holds ``g = 1..n``, so with 0-based
indices the flattened position of entry ``(p, g)`` is ``p * n + g``. The solo-polynomial operator
``<z, z>`` (eq 10) is the same map with ``alpha = z``; its diagonal entries are ``d * z_p^(d-1)``.

The columns are far from independent, which least-squares/RLS users should know: degree 1 gives
an array of ones; at degree 2 every entry is ``z_g + alpha_p``, so ``<z, alpha>`` spans only
``2n - 1`` dimensions and ``<z, z>`` ``n``; and ``<z, z>`` is symmetric in ``(p, g)`` at every
degree, so ``n (n - 1) / 2`` of its columns repeat others.
"""

import torch
from torch import Tensor

from ._validation import check_degree, check_vectors

__all__ = ["polynomial_operator", "polynomial_operator_core"]


def _powers(x: Tensor, degree: int) -> Tensor:
    """``(*batch, n, d)`` powers ``x^0 .. x^(d-1)`` by repeated products (clean gradients at 0)."""
    powers = [torch.ones_like(x)]
    for _ in range(degree - 1):
        powers.append(powers[-1] * x)
    return torch.stack(powers, dim=-1)


def polynomial_operator_core(z: Tensor, alpha: Tensor, degree: int) -> Tensor:
    """Polynomial operator without validation (TorchScript-compatible); see the module docstring.

    Args:
        z: ``(*batch, n)`` z-scored inputs.
        alpha: ``(*batch, n)`` second argument (``a``, ``v`` or ``z`` itself).
        degree: ``d >= 1``.

    Returns:
        ``(*batch, n * n)``, entry ``(p, g)`` at position ``p * n + g``.
    """
    z_descending = _powers(z, degree).flip(-1)  # z_g^(d-1-e) for e = 0..d-1
    alpha_ascending = _powers(alpha, degree)  # alpha_p^e
    operator = (alpha_ascending.unsqueeze(-2) * z_descending.unsqueeze(-3)).sum(-1)
    return operator.flatten(start_dim=-2)


def polynomial_operator(z: Tensor, alpha: Tensor, degree: int) -> Tensor:
    """Polynomial operator ``<z, alpha>`` of eq 9 (eq 10 with ``alpha = z``).

    Args:
        z: ``(*batch, n)`` z-scored inputs.
        alpha: ``(*batch, n)`` second argument (``a``, ``v`` or ``z`` itself).
        degree: ``d >= 1`` (the paper's ``d_j``; the polynomials have degree ``d - 1``).

    Returns:
        ``(*batch, n * n)`` with ``sum_{q=1..d} z_g^(d-q) alpha_p^(q-1)`` at position ``p * n + g``.

    Raises:
        ValueError: on a degree that is not an integer >= 1, mismatched shapes or dtypes, a
            missing feature dimension, NaN/inf.
    """
    degree = check_degree(degree)
    check_vectors({"z": z, "alpha": alpha})
    return polynomial_operator_core(z, alpha, degree)
