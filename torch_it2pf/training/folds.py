"""Cross-validation folds of the tuner: kinematics per segment computed once, pooled metrics.

The kinematics (filtered z-scores and derivatives, eq 7) depend only on the input scaling and the
derivative filter, which tuning leaves alone, so :class:`FoldKinematics` computes them once per
dataset segment and stacks them for any part (the filter restarts at every segment, as in
``fit``). :func:`cross_validated` is the held-out score the tuner reports: per fold, H refitted on
the fold's training episodes (full sequence), predictions on its validation episodes, pooled.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from torch_it2pf.data.splits import DatasetSplit, Segment
from torch_it2pf.models import GPIT2PFL
from torch_it2pf.models.kinematics import Kinematics
from torch_it2pf.training.evaluation import prediction_metrics
from torch_it2pf.training.prepared import PreparedData
from torch_it2pf.training.tuning import refit_consequents

__all__ = ["FoldKinematics", "cross_validated"]


class FoldKinematics:
    """Kinematics of every segment of ``splits``, computed once with ``model.features``.

    Args:
        model: the fitted GP-IT2PFL (its input scaling and derivative filter are used).
        data: the prepared dataset.
        splits: the splits whose train, val and test segments are needed.
    """

    def __init__(self, model: GPIT2PFL, data: PreparedData, splits: list[DatasetSplit]) -> None:
        self.data = data
        segments = dict.fromkeys(
            s for split in splits for s in split.train + split.val + split.test
        )
        self.cache = {s: model.features(data.x_all[s.start : s.stop], data.dt) for s in segments}

    def part(self, segments: tuple[Segment, ...]) -> tuple[Kinematics, np.ndarray]:
        """Stacked kinematics (each ``(N, n)``) and targets ``(N, p)`` of ``segments``."""
        kins = [self.cache[s] for s in segments]
        kin = Kinematics(*(torch.cat([k[i] for k in kins]) for i in range(3)))
        return kin, np.concatenate([self.data.y_all[s.start : s.stop] for s in segments])

    def metrics(self, model: GPIT2PFL, segments: tuple[Segment, ...]) -> dict:
        """:func:`~torch_it2pf.training.evaluation.prediction_metrics` of ``model`` there."""
        kin, y = self.part(segments)
        with torch.no_grad():
            pred = model.infer(kin)
        return prediction_metrics(
            y, pred.y.numpy(), self.data.output_names, (pred.firing_lower, pred.firing_upper)
        )


def cross_validated(model: GPIT2PFL, kin: FoldKinematics, folds: list[DatasetSplit]) -> dict:
    """Pooled held-out metrics: per fold, H refitted on its training episodes (full sequence)."""
    y_true, y_pred, lower, upper = [], [], [], []
    for fold in folds:
        trial = refit_consequents(copy.deepcopy(model), *kin.part(fold.train))
        val_kin, val_y = kin.part(fold.val)
        with torch.no_grad():
            pred = trial.infer(val_kin)
        y_true.append(val_y)
        y_pred.append(pred.y.numpy())
        lower.append(pred.firing_lower)
        upper.append(pred.firing_upper)
    return prediction_metrics(
        np.concatenate(y_true),
        np.concatenate(y_pred),
        kin.data.output_names,
        (torch.cat(lower), torch.cat(upper)),
    )
