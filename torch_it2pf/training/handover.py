"""Handover timing of the peg-transfer experiment (paper section IV-B, Fig. 6b).

The paper compares when the real and the estimated assistant gripper open to take the object over
(7.47 s against 0.93 s later). Here the opening time of a jaw-angle trajectory is the time at
which it first rises through a threshold (by default halfway between the smallest and largest jaw
angle of the training targets): the first sample above the threshold whose predecessor is not,
measured from the start of the episode. A rising crossing, not merely a sample above: a causal
predictor's first few samples carry the derivative filter's start-up transient, which can start
above the threshold without the jaw opening. The timing difference is predicted minus true, per
test episode.
"""

from __future__ import annotations

import numpy as np

__all__ = ["first_opening_time", "handover_timing"]


def first_opening_time(theta: np.ndarray, threshold: float, dt: float) -> float | None:
    """Seconds from the start to the first rise of ``theta (N,)`` through ``threshold`` (a sample
    above it after one at or below it), or None if there is none.

    Raises:
        ValueError: if ``theta`` is not a finite 1-D array or ``dt <= 0``.
    """
    theta = np.asarray(theta, dtype=np.float64)
    if theta.ndim != 1 or not np.all(np.isfinite(theta)):
        raise ValueError(f"theta must be a finite 1-D array, got shape {theta.shape}")
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    above = theta > threshold
    rising = np.flatnonzero(above[1:] & ~above[:-1]) + 1
    return float(rising[0] * dt) if rising.size else None


def handover_timing(theta_true: np.ndarray, theta_pred: np.ndarray, threshold: float,
                    dt: float) -> dict[str, float | None]:
    """Opening times of the true and predicted jaw angle of one episode and their difference.

    Args:
        theta_true, theta_pred: ``(N,)`` jaw angles (rad) of the same episode.
        threshold: opening threshold (rad).
        dt: sample time in s.

    Returns:
        ``{"true_s", "predicted_s", "difference_s"}``; the difference (predicted - true) is None
        when either never opens.
    """
    if np.shape(theta_true) != np.shape(theta_pred):
        raise ValueError(f"theta_true and theta_pred differ in shape: {np.shape(theta_true)} and "
                         f"{np.shape(theta_pred)}")
    true_s = first_opening_time(theta_true, threshold, dt)
    pred_s = first_opening_time(theta_pred, threshold, dt)
    diff = None if true_s is None or pred_s is None else pred_s - true_s
    return {"true_s": true_s, "predicted_s": pred_s, "difference_s": diff}
