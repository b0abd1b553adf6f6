"""Input validation shared by the filtering modules (Python only, never scripted)."""

import torch
from torch import Tensor

__all__ = ["check_finite", "check_trailing"]


def check_finite(name: str, x: Tensor) -> None:
    """Raise ValueError if ``x`` is not a floating tensor or holds NaN/inf."""
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must have a floating dtype, got {x.dtype}")
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name} contains NaN or inf")


def check_trailing(name: str, x: Tensor, trailing: tuple[int, ...], pattern: str) -> None:
    """Raise ValueError unless ``x`` is finite and its trailing dimensions equal ``trailing``."""
    check_finite(name, x)
    if x.dim() < len(trailing) or tuple(x.shape[x.dim() - len(trailing) :]) != trailing:
        raise ValueError(f"{name} must have shape {pattern}, got {tuple(x.shape)}")
