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
from .operator import polynomial_operator_core

__all__ = ["linear_regressor", "polynomial_regressor", "polynomial_regressor_core"]


def polynomial_regressor_core(
    z: Tensor, v: Tensor | None, a: Tensor | None, degree: int, bias: bool, terms: list[str]
) -> Tensor:
    """Polynomial regressor without validation (TorchScript-compatible).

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
    blocks: list[Tensor] = []
    for term in terms:
        if term == "zz":
            blocks.append(polynomial_operator_core(z, z, degree))
        elif term == "zv":
            if v is None:
                raise ValueError("terms include 'zv' but v is None")
            blocks.append(polynomial_operator_core(z, v, degree))
        elif term == "za":
            if a is None:
                raise ValueError("terms include 'za' but a is None")
            blocks.append(polynomial_operator_core(z, a, degree))
        else:
            raise ValueError("unknown polynomial term " + term + "; valid terms: za, zv, zz")
    if bias:
        blocks.append(torch.ones_like(z[..., :1]))
    return torch.cat(blocks, dim=-1)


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
    check_vectors({"z": z, "v": v if "zv" in term_list else None,
                   "a": a if "za" in term_list else None})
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
