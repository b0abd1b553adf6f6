"""Input validation shared by the clustering modules (Python only, never scripted)."""

from collections.abc import Sequence

from torch import Tensor

from torch_it2pf._validation import check_finite

__all__ = ["check_samples", "column_label"]


def column_label(index: int, names: Sequence[str] | None) -> str:
    """Name a column by its index and, when the caller gave names, by its name."""
    if names is None:
        return f"column {index}"
    return f"column {index} ({names[index]!r})"


def check_samples(name: str, x: Tensor, min_rows: int = 1) -> None:
    """Raise ValueError unless ``x`` is a finite ``(N, n)`` matrix with ``N >= min_rows``."""
    check_finite(x, name)
    if x.dim() != 2:
        raise ValueError(f"{name} must have shape (N, n), got {tuple(x.shape)}")
    if x.shape[0] < min_rows:
        raise ValueError(f"{name} needs at least {min_rows} rows, got {x.shape[0]}")
    if x.shape[1] < 1:
        raise ValueError(f"{name} needs at least one column, got shape {tuple(x.shape)}")
