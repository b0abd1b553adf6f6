"""Regressor input features: positions only, or positions with causal finite-difference kinematics.

``"position"`` uses the leader-limb samples ``x`` as they are (the paper's NN and GP baselines).
``"kinematic"`` appends velocity and acceleration, the derivatives the GP-IT2PFL regressor uses
(eq 11), estimated here by a causal backward difference within each episode:

    v_t = (x_t - x_{t-1}) / dt,        a_t = (v_t - v_{t-1}) / dt,

with ``v = 0`` on an episode's first sample and ``a = 0`` on its first two (no history yet). It is
the simple causal estimate the baselines use (GP-IT2PFL's constant-acceleration filter,
``torch_it2pf.filtering``, is less noisy). The streaming form carries ``x_{t-1}``, ``v_{t-1}``
and a sample count in an explicit state, and reproduces the batch form exactly.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "FEATURE_KINDS",
    "backward_difference",
    "backward_difference_step",
    "build_features",
    "feature_dim",
    "init_feature_state",
]

FEATURE_KINDS = ("position", "kinematic")


def feature_dim(kind: str, n_inputs: int) -> int:
    """Number of features built from ``n_inputs`` input columns."""
    if kind not in FEATURE_KINDS:
        raise ValueError(f"features must be one of {list(FEATURE_KINDS)}, got {kind!r}")
    return n_inputs if kind == "position" else 3 * n_inputs


def backward_difference(x: Tensor, dt: float, episode_index: Tensor) -> tuple[Tensor, Tensor]:
    """Causal per-episode velocity and acceleration of ``x``.

    Args:
        x: ``(N, n)`` samples, episodes contiguous.
        dt: sample time in s.
        episode_index: ``(N,)`` int episode ids.

    Returns:
        ``(v, a)``, each ``(N, n)``.
    """
    n = x.shape[0]
    position = torch.arange(n, device=x.device)
    starts = torch.ones(n, dtype=torch.bool, device=x.device)
    starts[1:] = episode_index[1:] != episode_index[:-1]
    start_of_run = torch.cummax(torch.where(starts, position, 0), dim=0).values
    age = (position - start_of_run).unsqueeze(-1)  # samples since the episode began
    v = torch.zeros_like(x)
    v[1:] = (x[1:] - x[:-1]) / dt
    v = torch.where(age >= 1, v, 0.0)
    a = torch.zeros_like(x)
    a[1:] = (v[1:] - v[:-1]) / dt
    a = torch.where(age >= 2, a, 0.0)
    return v, a


def build_features(x: Tensor, dt: float, episode_index: Tensor, kind: str) -> Tensor:
    """Features ``(N, feature_dim(kind, n))`` of ``x (N, n)``: ``x`` or ``[x, v, a]``."""
    feature_dim(kind, x.shape[-1])
    if kind == "position":
        return x
    v, a = backward_difference(x, dt, episode_index)
    return torch.cat([x, v, a], dim=-1)


def init_feature_state(
    batch_size: int,
    n_inputs: int,
    kind: str,
    dtype: torch.dtype,
    device: torch.device | None = None,
) -> dict[str, Tensor]:
    """Initial streaming state: empty for ``"position"``, else previous ``x``, ``v`` and a count."""
    feature_dim(kind, n_inputs)
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if kind == "position":
        return {}
    zeros = torch.zeros(batch_size, n_inputs, dtype=dtype, device=device)
    return {
        "x_prev": zeros,
        "v_prev": zeros.clone(),
        "count": torch.zeros(batch_size, dtype=torch.int64, device=device),
    }


def backward_difference_step(
    x_t: Tensor, x_prev: Tensor, v_prev: Tensor, count: Tensor, dt: float
) -> tuple[Tensor, Tensor, Tensor]:
    """One causal step: ``x_t (B, n)`` and the state give ``(v_t, a_t, count + 1)``.

    ``count`` ``(B,)`` is the number of samples already seen (saturated at 2, all that matters).
    TorchScript-compatible.
    """
    seen = count.unsqueeze(-1)
    v_t = torch.where(seen >= 1, (x_t - x_prev) / dt, torch.zeros_like(x_t))
    a_t = torch.where(seen >= 2, (v_t - v_prev) / dt, torch.zeros_like(x_t))
    return v_t, a_t, torch.clamp(count + 1, max=2)
