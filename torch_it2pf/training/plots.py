"""Figures (PNG, matplotlib Agg): membership FOUs per rule and predicted vs actual trajectories.

* :func:`plot_membership` is the paper's Fig. 3: for every rule, the grade against time on one
  episode, the band between LMF and UMF (eq 19) shaded, with the FCM grade (eq 6, the GP's prior
  mean) and the GP posterior mean (eq 18) as lines.
* :func:`plot_predictions` is Fig. 6: one panel per output axis, actual against predicted (one line
  per model); angle axes (:func:`~torch_it2pf.training.evaluation.is_angle`), such as the gripper
  jaw angle, are drawn in degrees.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from torch_it2pf.models import GPIT2PFL  # noqa: E402
from torch_it2pf.training.evaluation import is_angle  # noqa: E402

__all__ = ["plot_membership", "plot_predictions", "save_figure"]


def plot_membership(
    model: GPIT2PFL, x: np.ndarray, dt: float, path: str | Path, title: str = ""
) -> Path:
    """Writes the FOU of every rule along one episode ``x (N, n)`` to ``path``.

    Returns:
        ``path``.
    """
    kin = model.features(x, dt)
    with torch.no_grad():
        lower, upper = model.firing_interval(kin.position)
        prior = model.grades(kin.position)
        mean = (
            model.membership.posterior(model.antecedent(kin.position))[0]
            if model.config.membership == "gp"
            else prior
        )
    t = np.arange(x.shape[0]) * dt
    l = lower.shape[1]
    fig, axes = plt.subplots(l, 1, figsize=(8, 1.8 * l + 0.6), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.fill_between(
            t,
            lower[:, j].numpy(),
            upper[:, j].numpy(),
            color="gold",
            alpha=0.6,
            label="FOU (LMF..UMF)",
        )
        ax.plot(t, lower[:, j].numpy(), "k-", lw=0.6)
        ax.plot(t, upper[:, j].numpy(), "k-", lw=0.6)
        ax.plot(t, prior[:, j].numpy(), "b--", lw=0.8, label="FCM grade (prior mean)")
        ax.plot(t, mean[:, j].numpy(), "r-", lw=0.8, label="GP posterior mean")
        ax.set_ylabel(f"B{j + 1}")
        ax.set_ylim(-0.05, 1.05)
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title or "IT2 membership functions per rule")
    return save_figure(fig, path)


def plot_predictions(
    y_true: np.ndarray,
    predictions: dict[str, np.ndarray],
    names: list[str],
    dt: float,
    path: str | Path,
    title: str = "",
) -> Path:
    """Writes actual vs predicted ``(N, p)`` trajectories, one panel per axis, to ``path``.

    Args:
        y_true: ``(N, p)`` actual outputs of one episode.
        predictions: ``{model label: (N, p)}``.
        names: the ``p`` output names (angles are converted to degrees).
        dt: sample time in s.
    """
    t = np.arange(y_true.shape[0]) * dt
    p = y_true.shape[1]
    fig, axes = plt.subplots(p, 1, figsize=(8, 1.7 * p + 0.6), sharex=True, squeeze=False)
    for k, ax in enumerate(axes[:, 0]):
        scale, unit = (180.0 / math.pi, "deg") if is_angle(names[k]) else (1.0, "")
        ax.plot(t, scale * y_true[:, k], "k-", lw=1.2, label="actual")
        for label, y_pred in predictions.items():
            ax.plot(t, scale * y_pred[:, k], "--", lw=1.0, label=label)
        ax.set_ylabel(f"{names[k]} ({unit})" if unit else names[k])
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=min(4, len(predictions) + 1))
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title or "actual vs predicted")
    return save_figure(fig, path)


def save_figure(fig: plt.Figure, path: str | Path, dpi: int = 110) -> Path:
    """Lays out ``fig``, writes it as PNG to ``path`` (parents created), closes it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
