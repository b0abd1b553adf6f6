"""Input checks for the polynomial operator and regressors (kept out of the scripted cores)."""

import torch
from torch import Tensor

__all__ = ["POLYNOMIAL_TERMS", "all_finite", "check_degree", "check_terms", "check_vectors"]

POLYNOMIAL_TERMS = ("za", "zv", "zz")


def all_finite(tensor: Tensor) -> bool:
    """Whether every entry is finite: a finite sum proves it in one reduction (a NaN or inf entry
    always makes the sum non-finite); only a non-finite sum needs the entrywise test."""
    return bool(torch.isfinite(tensor.sum())) or bool(torch.isfinite(tensor).all())


def check_degree(degree: object) -> int:
    """Requires an integer degree ``d >= 1`` (eq 9) and returns it."""
    if isinstance(degree, bool) or not isinstance(degree, int):
        raise ValueError(f"degree must be an integer >= 1, got {degree!r}")
    if degree < 1:
        raise ValueError(f"degree must be >= 1, got {degree}")
    return degree


def check_terms(terms: object) -> list[str]:
    """Requires a non-empty sequence of distinct block names from :data:`POLYNOMIAL_TERMS`."""
    if isinstance(terms, str) or not isinstance(terms, (tuple, list)):
        raise ValueError(
            f"terms must be a tuple of block names from {POLYNOMIAL_TERMS}, got {terms!r}"
        )
    if not terms:
        raise ValueError(f"terms must name at least one block from {POLYNOMIAL_TERMS}")
    unknown = [term for term in terms if term not in POLYNOMIAL_TERMS]
    if unknown:
        raise ValueError(
            f"unknown polynomial terms {unknown}; valid terms: {', '.join(POLYNOMIAL_TERMS)}"
        )
    if len(set(terms)) != len(terms):
        raise ValueError(f"terms must not repeat a block, got {tuple(terms)}")
    return list(terms)


def check_vectors(named: dict[str, Tensor | None]) -> None:
    """Requires finite floating tensors ``(*batch, n)`` with ``n >= 1`` and one shape and dtype.

    Entries whose value is None are skipped.
    """
    present = {name: tensor for name, tensor in named.items() if tensor is not None}
    for name, tensor in present.items():
        if not isinstance(tensor, Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(tensor).__name__}")
        if not tensor.is_floating_point():
            raise ValueError(f"{name} must have a floating dtype, got {tensor.dtype}")
        if tensor.ndim == 0 or tensor.shape[-1] == 0:
            raise ValueError(
                f"{name} must have shape (*batch, n) with n >= 1, got {tuple(tensor.shape)}"
            )
        if not all_finite(tensor.detach()):
            raise ValueError(f"{name} contains NaN or inf")
    shapes = {name: tuple(tensor.shape) for name, tensor in present.items()}
    if len(set(shapes.values())) > 1:
        raise ValueError(f"inputs must share one shape (*batch, n), got {shapes}")
    dtypes = {name: tensor.dtype for name, tensor in present.items()}
    if len(set(dtypes.values())) > 1:
        raise ValueError(f"inputs must share one dtype, got {dtypes}")
