"""Handover timing of the peg-transfer experiment (paper section IV-B, Fig. 6b).

The paper compares when the real and the estimated assistant gripper open to take the object over
(7.47 s against 0.93 s later). Here the opening time of a jaw-angle trajectory is the time at
which it first rises through a threshold (by default halfway between the smallest and largest jaw
angle of the training targets) and then stays above it for at least ``hold_s`` (default 0.25 s):
the first sample above the threshold whose predecessor is not, measured from the start of the
episode. A rising crossing, not merely a sample above: a causal predictor's first samples carry
the derivative filter's start-up transient, which can start above the threshold. A crossing that
holds: a predicted angle hovering near the threshold chatters across it for a few samples (on
the shipped peg-transfer data the fuzzy models and the GP did so within the first 0.2 s of every
test episode), which would command no handover. With ``hold_s`` from 0.1 to 0.5 s every model's
opening time on the shipped test episodes was the same. The timing difference is predicted minus
true, per test episode.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HOLD_S", "first_opening_time", "handover_timing"]


HOLD_S = 0.25


def first_opening_time(
    theta: np.ndarray, threshold: float, dt: float, hold_s: float = HOLD_S
) -> float | None:
    """Seconds from the start to the first rise of ``theta (N,)`` through ``threshold`` (a sample
    above it after one at or below it) after which it stays above for ``hold_s`` seconds (or to
    the end of the episode), or None if there is none.

    Raises:
        ValueError: if ``theta`` is not a finite 1-D array, ``dt <= 0`` or ``hold_s < 0``.
    """
    theta = np.asarray(theta, dtype=np.float64)
    if theta.ndim != 1 or not np.all(np.isfinite(theta)):
        raise ValueError(f"theta must be a finite 1-D array, got shape {theta.shape}")
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if not hold_s >= 0:
        raise ValueError(f"hold_s must be >= 0, got {hold_s}")
    above = theta > threshold
    hold = max(1, int(round(hold_s / dt)))
    for rise in np.flatnonzero(above[1:] & ~above[:-1]) + 1:
        if above[rise : rise + hold].all():
            return float(rise * dt)
    return None


def handover_timing(
    theta_true: np.ndarray,
    theta_pred: np.ndarray,
    threshold: float,
    dt: float,
    hold_s: float = HOLD_S,
) -> dict[str, float | None]:
    """Opening times of the true and predicted jaw angle of one episode and their difference.

    Args:
        theta_true, theta_pred: ``(N,)`` jaw angles (rad) of the same episode.
        threshold: opening threshold (rad).
        dt: sample time in s.
        hold_s: how long the angle must stay above the threshold after the rise.

    Returns:
        ``{"true_s", "predicted_s", "difference_s"}``; the difference (predicted - true) is None
        when either never opens.
    """
    if np.shape(theta_true) != np.shape(theta_pred):
        raise ValueError(
            f"theta_true and theta_pred differ in shape: {np.shape(theta_true)} and "
            f"{np.shape(theta_pred)}"
        )
    true_s = first_opening_time(theta_true, threshold, dt, hold_s)
    pred_s = first_opening_time(theta_pred, threshold, dt, hold_s)
    diff = None if true_s is None or pred_s is None else pred_s - true_s
    return {"true_s": true_s, "predicted_s": pred_s, "difference_s": diff}
