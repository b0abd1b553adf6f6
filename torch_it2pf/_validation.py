"""Input validation shared by every regressor's ``fit``/``predict``/``step``.

Each check raises :class:`ValueError` with a message naming the argument and the problem (shape,
NaN/inf, constant column, length mismatch, episode layout), so models never fail deep inside the
numerics. The functions convert NumPy arrays, lists and tensors to a torch tensor of the requested
floating dtype.
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "DTYPES",
    "as_float_tensor",
    "check_at_least",
    "check_batch_size",
    "check_choice",
    "check_dt",
    "check_episode_index",
    "check_finite",
    "check_matrix",
    "check_non_constant_columns",
    "constant_columns",
    "resolve_dtype",
    "validate_fit_data",
    "validate_predict_data",
]

DTYPES: dict[str, torch.dtype] = {"float32": torch.float32, "float64": torch.float64}


def resolve_dtype(name: str) -> torch.dtype:
    """Maps a dtype name (``"float32"`` or ``"float64"``) to the torch dtype."""
    if name not in DTYPES:
        raise ValueError(f"dtype must be one of {sorted(DTYPES)}, got {name!r}")
    return DTYPES[name]


def as_float_tensor(value: object, name: str, dtype: torch.dtype) -> Tensor:
    """Converts a tensor, NumPy array or nested list to a floating tensor of ``dtype``."""
    if isinstance(value, Tensor):
        tensor = value
    else:
        try:
            tensor = torch.as_tensor(np.asarray(value))
        except (TypeError, ValueError, RuntimeError) as err:
            raise ValueError(f"{name} must be a numeric array, got {type(value).__name__}") from err
    if tensor.dtype == torch.bool or tensor.is_complex():
        raise ValueError(f"{name} must hold real numbers, got dtype {tensor.dtype}")
    return tensor.to(dtype)


def check_finite(tensor: Tensor, name: str) -> None:
    """Requires a floating-point tensor without NaN or inf; names the first offending entry."""
    if not isinstance(tensor, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(tensor).__name__}")
    if not tensor.is_floating_point():
        raise ValueError(f"{name} must have a floating dtype, got {tensor.dtype}")
    bad = ~torch.isfinite(tensor)
    if bool(bad.any()):
        first = tuple(int(i) for i in bad.nonzero()[0])
        raise ValueError(
            f"{name} contains NaN or inf in {int(bad.sum())} entries (first at index {first})"
        )


def check_matrix(tensor: Tensor, name: str, n_columns: int | None = None) -> None:
    """Requires a finite ``(N, n)`` matrix with ``N >= 1`` and, if given, ``n == n_columns``."""
    if tensor.ndim != 2:
        raise ValueError(f"{name} must be 2-D (N, n), got shape {tuple(tensor.shape)}")
    if tensor.shape[0] == 0 or tensor.shape[1] == 0:
        raise ValueError(
            f"{name} must have at least one row and one column, got shape {tuple(tensor.shape)}"
        )
    if n_columns is not None and tensor.shape[1] != n_columns:
        raise ValueError(
            f"{name} has {tensor.shape[1]} features but the model was fitted with {n_columns}"
        )
    check_finite(tensor, name)


def constant_columns(matrix: Tensor | np.ndarray) -> list[int]:
    """Indices of the constant columns of the ``(N, n)`` matrix (none when ``N = 0``)."""
    values = torch.as_tensor(matrix)
    if values.shape[0] == 0:
        return []
    return (values.amax(dim=0) == values.amin(dim=0)).nonzero().flatten().tolist()


def check_non_constant_columns(tensor: Tensor, name: str) -> None:
    """Raises if a column of the ``(N, n)`` matrix is constant (its z-score would divide by 0)."""
    constant = constant_columns(tensor)
    if constant:
        raise ValueError(
            f"{name} has constant column(s) {constant}: a constant input carries no "
            "information and cannot be z-scored; drop it"
        )


def check_batch_size(batch_size: object) -> int:
    """``batch_size`` of ``init_state``: an int >= 1 (ValueError otherwise)."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"init_state needs a batch size that is an int >= 1, got {batch_size!r}")
    return batch_size


def check_dt(dt: object) -> float:
    """Requires the sample time ``dt`` (s) to be a finite positive number and returns it."""
    try:
        value = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}") from err
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"dt must be a positive finite number of seconds, got {value}")
    return value


def check_episode_index(episode_index: object, n_samples: int) -> Tensor:
    """Validates per-sample episode ids, ``None`` meaning one episode.

    Args:
        episode_index: ``(N,)`` integer ids; the samples of each episode must be contiguous.
        n_samples: ``N``.

    Returns:
        ``(N,)`` int64 tensor.
    """
    if episode_index is None:
        return torch.zeros(n_samples, dtype=torch.int64)
    ids = (
        episode_index
        if isinstance(episode_index, Tensor)
        else torch.as_tensor(np.asarray(episode_index))
    )
    if ids.is_floating_point() or ids.is_complex() or ids.dtype == torch.bool:
        raise ValueError(f"episode_index must hold integers, got dtype {ids.dtype}")
    if ids.shape != (n_samples,):
        raise ValueError(
            f"episode_index must have shape ({n_samples},) to match x, got {tuple(ids.shape)}"
        )
    ids = ids.to(torch.int64)
    n_runs = 1 + int((ids[1:] != ids[:-1]).sum()) if n_samples else 0
    if n_runs != int(torch.unique(ids).numel()):
        raise ValueError(
            "episode_index is not contiguous: the samples of each episode must form one block"
        )
    return ids


def validate_fit_data(
    x: object, y: object, dt: object, episode_index: object, dtype: torch.dtype
) -> tuple[Tensor, Tensor, float, Tensor]:
    """Validates training data: finite ``x (N, n)`` without constant columns, ``y (N, p)``, dt, ids.

    Returns:
        ``(x, y, dt, episode_index)`` as ``dtype`` tensors, a float and an int64 tensor.
    """
    x_t = as_float_tensor(x, "x", dtype)
    y_t = as_float_tensor(y, "y", dtype)
    check_matrix(x_t, "x")
    check_matrix(y_t, "y")
    if x_t.shape[0] != y_t.shape[0]:
        raise ValueError(
            f"x and y must have the same number of samples, got {x_t.shape[0]} and {y_t.shape[0]}"
        )
    if x_t.shape[0] < 2:
        raise ValueError(f"fit needs at least 2 samples, got {x_t.shape[0]}")
    check_non_constant_columns(x_t, "x")
    return x_t, y_t, check_dt(dt), check_episode_index(episode_index, x_t.shape[0])


def validate_predict_data(
    x: object, dt: object, episode_index: object, n_inputs: int, dtype: torch.dtype
) -> tuple[Tensor, float, Tensor]:
    """Validates query data ``x (N, n)`` against the fitted feature count ``n_inputs``."""
    x_t = as_float_tensor(x, "x", dtype)
    check_matrix(x_t, "x", n_columns=n_inputs)
    return x_t, check_dt(dt), check_episode_index(episode_index, x_t.shape[0])


def check_at_least(option: str, value: float | None, minimum: float) -> None:
    """Requires an option's ``value`` (None: unset) to be at least ``minimum``."""
    if value is not None and not value >= minimum:
        raise ValueError(f"{option} must be >= {minimum:g}, got {value}")


def check_choice(option: str, value: str, choices: Collection[str]) -> None:
    """Requires an option's ``value`` to be one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{option} must be one of {', '.join(choices)}, got {value!r}")
