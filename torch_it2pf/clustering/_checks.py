"""Input validation shared by the clustering modules (Python only, never scripted)."""

from collections.abc import Sequence

import torch
from torch import Tensor

__all__ = ["check_finite", "check_samples", "column_label"]


def column_label(index: int, names: Sequence[str] | None) -> str:
    """Name a column by its index and, when the caller gave names, by its name."""
    if names is None:
        return f"column {index}"
    return f"column {index} ({names[index]!r})"


def check_finite(name: str, x: Tensor) -> None:
    """Raise ValueError if ``x`` is not a floating tensor or holds NaN/inf."""
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must have a floating dtype, got {x.dtype}")
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name} contains NaN or inf")


def check_samples(name: str, x: Tensor, min_rows: int = 1) -> None:
    """Raise ValueError unless ``x`` is a finite ``(N, n)`` matrix with ``N >= min_rows``."""
    check_finite(name, x)
    if x.dim() != 2:
        raise ValueError(f"{name} must have shape (N, n), got {tuple(x.shape)}")
    if x.shape[0] < min_rows:
        raise ValueError(f"{name} needs at least {min_rows} rows, got {x.shape[0]}")
    if x.shape[1] < 1:
        raise ValueError(f"{name} needs at least one column, got shape {tuple(x.shape)}")
