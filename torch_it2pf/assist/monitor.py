"""Scores the safety layer thresholds: distance of the input to the training data, and the width
of the model's type-reduced interval; calibrated on the training inputs.

* GP-IT2PFL (eager or exported): the **FCM grade-weighted distance** of the z-scored input to the
  rule centres, ``D(z) = sum_j w_j(z) ||z - c_j||`` with the FCM grades ``w_j`` of eq 6 (they sum
  to one). It is small inside the clusters and grows linearly far from all of them. A test on the
  largest upper membership alone cannot flag such inputs here: the GP membership's prior mean is
  the FCM grade, and with grades summing to one the largest stays >= 1/l everywhere, however far
  the input is.
* Baselines (no memberships): the **RMS z-score** ``sqrt(mean_k ((x_k - mu_k) / s_k)^2)`` with the
  training mean and standard deviation of the inputs.
* Uncertainty (fuzzy models only): ``max_k (y_r,k - y_l,k) / s_k``, the type-reduced interval of
  eq 21-22 in units of the training output standard deviation ``s_k``.

Both use the raw (unfiltered) z-scores, so the batch calibration and the streaming loop score the
same quantity.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from torch_it2pf.clustering import fcm_membership

__all__ = [
    "Calibration",
    "calibrate",
    "grade_weighted_distance",
    "interval_width",
    "zscore_distance",
]


def grade_weighted_distance(z: Tensor, centers: Tensor, chi: float) -> Tensor:
    """``sum_j w_j(z) ||z - c_j||`` with FCM grades ``w_j`` (eq 6).

    Args:
        z: ``(*batch, n)`` z-scored inputs.
        centers: ``(l, n)`` rule centres (z-score space).
        chi: FCM exponent (> 1).

    Returns:
        ``(*batch,)`` distances in z-score units.
    """
    grades = fcm_membership(z, centers, chi)
    dist = torch.linalg.vector_norm(z.unsqueeze(-2) - centers, dim=-1)
    return (grades * dist).sum(-1)


def zscore_distance(x: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    """Root-mean-square z-score ``sqrt(mean_k ((x_k - mu_k) / s_k)^2)``.

    Args:
        x: ``(*batch, n)`` inputs; ``mean``, ``std``: ``(n,)`` training statistics, ``std > 0``.

    Returns:
        ``(*batch,)``.
    """
    if bool((std <= 0).any()):
        raise ValueError("std must be positive in every component")
    return ((x - mean) / std).square().mean(-1).sqrt()


def interval_width(y_lower: Tensor, y_upper: Tensor, scale: Tensor) -> Tensor:
    """``max_k (y_upper,k - y_lower,k) / scale_k``, ``(*batch, p) -> (*batch,)``."""
    if bool((scale <= 0).any()):
        raise ValueError("scale must be positive in every component")
    return ((y_upper - y_lower) / scale).amax(-1)


@dataclass(frozen=True)
class Calibration:
    """Largest scores over the training inputs (``nan`` width for models without an interval).

    Attributes:
        max_distance: largest input distance score seen in training.
        max_width: largest interval width score seen in training.
        n_samples: number of training samples scored.
    """

    max_distance: float
    max_width: float
    n_samples: int

    def thresholds(self, ood_factor: float, uncertainty_factor: float) -> tuple[float, float]:
        """``(max_distance, max_width)`` thresholds for the safety layer (``inf`` = off)."""
        width = math.inf if math.isnan(self.max_width) else uncertainty_factor * self.max_width
        return ood_factor * self.max_distance, width


def calibrate(predictor, episodes: Iterable[np.ndarray]) -> Calibration:
    """Scores every training episode with ``predictor.scores`` and keeps the maxima.

    Args:
        predictor: a :class:`~torch_it2pf.assist.predictor.StreamingPredictor`.
        episodes: ``(T_i, n)`` input arrays, one per training episode.

    Raises:
        ValueError: if there is no sample or a score is not finite.
    """
    dists, widths = [], []
    for x in episodes:
        d, w = predictor.scores(np.asarray(x, dtype=np.float64))
        dists.append(d)
        widths.append(w)
    if not dists or sum(d.size for d in dists) == 0:
        raise ValueError("calibrate needs at least one non-empty training episode")
    dist, width = np.concatenate(dists), np.concatenate(widths)
    if not np.all(np.isfinite(dist)):
        raise ValueError("input distance scores of the training data are not finite")
    max_width = math.nan if np.all(np.isnan(width)) else float(np.nanmax(width))
    return Calibration(float(dist.max()), max_width, int(dist.size))
