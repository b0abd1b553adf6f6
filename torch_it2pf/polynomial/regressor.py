"""Consequent regressors: the polynomial regressor ``Z_i`` of eq 11 and a first-order one.

``Z_i = [<z, a>, <z, v>, <z, z>]`` (eq 11) stacks three polynomial operators (eq 9-10) of the
z-scored input ``z``, its velocity ``v`` and acceleration ``a``; rule ``j`` predicts
``y^j = H^j Z_i``. ``terms`` selects and orders the blocks (the ablation "IT2 without cross
polynomial terms" keeps only ``("zz",)``) and ``bias=True`` appends a constant-1 column, which the
paper's regressor lacks. :func:`linear_regressor` gives the first-order TSK regressor ``[z, 1]``.
"""

import torch
from torch import Tensor

from ._validation import POLYNOMIAL_TERMS, check_degree, check_terms, check_vectors

__all__ = ["linear_regressor", "polynomial_regressor", "polynomial_regressor_core"]


def _powers(x: Tensor, degree: int) -> Tensor:
    """``(*batch, d)`` powers ``x^0 .. x^(d-1)`` of ``x (*batch,)`` by repeated products."""
    powers = [torch.ones_like(x)]
    for _ in range(degree - 1):
        powers.append(powers[-1] * x)
    return torch.stack(powers, dim=-1)


def polynomial_regressor_core(
    z: Tensor, v: Tensor | None, a: Tensor | None, degree: int, bias: bool, terms: list[str]
) -> Tensor:
    """Polynomial regressor without validation (TorchScript-compatible).

    Entry ``(p, g)`` of a block ``<z, alpha>`` (eq 9-10) is ``sum_e alpha_p^e z_g^(d-1-e)``,
    the ``(p, g)`` entry of ``A Z^T`` with ``A[p, e] = alpha_p^e`` and ``Z[g, e] = z_g^(d-1-e)``;
    stacking the ``alpha`` of every block gives all blocks from one batched matrix product
    (14 tensor operations instead of 35 block by block for the paper's three blocks at d = 2,
    which is what counts at batch 1 in a control loop). Equals
    :func:`~torch_it2pf.polynomial.polynomial_operator_core` block by block up to rounding.

    Args:
        z: ``(*batch, n)`` z-scored inputs.
        v: ``(*batch, n)`` velocities of ``z``, or None if ``"zv"`` is not in ``terms``.
        a: ``(*batch, n)`` accelerations of ``z``, or None if ``"za"`` is not in ``terms``.
        degree: ``d >= 1``.
        bias: append a constant-1 column.
        terms: distinct block names from ``("za", "zv", "zz")``, in output order.

    Returns:
        ``(*batch, len(terms) * n * n [+ 1])``.
    """
    alphas: list[Tensor] = []
    for term in terms:
        if term == "zz":
            alphas.append(z)
        elif term == "zv":
            if v is None:
                raise ValueError("terms include 'zv' but v is None")
            alphas.append(v)
        elif term == "za":
            if a is None:
                raise ValueError("terms include 'za' but a is None")
            alphas.append(a)
        else:
            raise ValueError("unknown polynomial term " + term + "; valid terms: za, zv, zz")
    alpha_powers = _powers(torch.stack(alphas, dim=-2), degree)  # (*batch, K, n, d)
    z_powers = _powers(z, degree).flip(-1).unsqueeze(-3)  # (*batch, 1, n, d), descending
    blocks = alpha_powers @ z_powers.transpose(-1, -2)  # (*batch, K, n, n)
    shape = list(z.shape[:-1])
    shape.append(-1)
    out = blocks.reshape(shape)
    if bias:
        out = torch.cat([out, torch.ones_like(z[..., :1])], dim=-1)
    return out


def polynomial_regressor(
    z: Tensor,
    v: Tensor | None,
    a: Tensor | None,
    degree: int,
    *,
    bias: bool = False,
    terms: tuple[str, ...] = POLYNOMIAL_TERMS,
) -> Tensor:
    """Augmented regressor ``Z_i = [<z, a>, <z, v>, <z, z>]`` of eq 11.

    Args:
        z: ``(*batch, n)`` z-scored inputs.
        v: ``(*batch, n)`` velocities (may be None when ``"zv"`` is not selected).
        a: ``(*batch, n)`` accelerations (may be None when ``"za"`` is not selected).
        degree: ``d >= 1`` of the polynomial operator (eq 9).
        bias: append a trailing constant-1 column.
        terms: which blocks, in which order; default the paper's ``("za", "zv", "zz")``.

    Returns:
        ``(*batch, len(terms) * n * n [+ 1])``; block ``b`` occupies columns
        ``b * n * n .. (b + 1) * n * n - 1`` in the layout of :func:`polynomial_operator`.

    Raises:
        ValueError: on a bad degree, unknown/repeated/no terms, a selected block whose input is
            None, mismatched shapes or dtypes, NaN/inf.
    """
    degree = check_degree(degree)
    term_list = check_terms(terms)
    for term, name, tensor in (("zv", "v", v), ("za", "a", a)):
        if term in term_list and tensor is None:
            raise ValueError(f"terms include {term!r} but {name} is None")
    check_vectors(
        {"z": z, "v": v if "zv" in term_list else None, "a": a if "za" in term_list else None}
    )
    return polynomial_regressor_core(z, v, a, degree, bool(bias), term_list)


def linear_regressor(z: Tensor, *, bias: bool = True) -> Tensor:
    """First-order (linear) TSK regressor ``[z, 1]`` for the ablation of Table I.

    Args:
        z: ``(*batch, n)`` z-scored inputs.
        bias: append a trailing constant-1 column.

    Returns:
        ``(*batch, n [+ 1])``.
    """
    check_vectors({"z": z})
    if not bias:
        return z
    return torch.cat([z, torch.ones_like(z[..., :1])], dim=-1)
