"""Input validation for the RLS modules (Python only, never scripted)."""

import torch
from torch import Tensor

__all__ = ["check_config", "check_tensor"]


def check_tensor(name: str, x: Tensor, shape: tuple[int, ...], dtype: torch.dtype) -> None:
    """Raise ValueError unless ``x`` is a finite tensor of exactly ``shape`` and ``dtype``."""
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if tuple(x.shape) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {tuple(x.shape)}")
    if x.dtype != dtype:
        raise ValueError(f"{name} must have dtype {dtype}, got {x.dtype}")
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{name} contains NaN or inf")


def check_config(
    n_rules: int,
    n_features: int,
    n_outputs: int,
    beta0: float,
    beta_star: float,
    delta: float,
    max_trace_ratio: float,
) -> None:
    """Raise ValueError on sizes below 1 or hyperparameters outside their domains."""
    if min(n_rules, n_features, n_outputs) < 1:
        raise ValueError(
            f"need n_rules, n_features, n_outputs >= 1, got {n_rules}, {n_features}, {n_outputs}"
        )
    if not 0.0 < beta0 <= 1.0:
        raise ValueError(f"beta0 must be in (0, 1], got {beta0}")
    if not 0.0 <= beta_star < float("inf"):
        raise ValueError(f"beta_star must be finite and >= 0, got {beta_star}")
    if not 0.0 < delta < float("inf") or not 0.0 < max_trace_ratio < float("inf"):
        raise ValueError(
            f"delta and max_trace_ratio must be finite and > 0, got {delta}, {max_trace_ratio}"
        )
