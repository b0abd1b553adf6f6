"""Model selection inside the training part: candidates scored on validation folds only.

``it2pf-train --select.candidates '{"rules 4": {"n_rules": 4}, "rules 8": {}}'`` (or a
``"select"`` block in a config file) fits every candidate (the model spec with the candidate's
field overrides) on validation folds carved from the *training* episodes
(:func:`~torch_it2pf.data.splits.validation_folds`: leave one training episode out, up to
``folds`` times; a single training episode is split in time with a gap) and keeps the one with
the lowest geometric mean of the folds' mean-axis RMSE (every fold's relative error counts
alike). The folds never contain a validation or test frame of the run's split: a fold's
split is rebuilt with empty ``val`` and ``test`` parts before anything is fitted or scored, so
no choice reads the held-out parts. The chosen model is then fitted on the whole training part.
"""

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from torch_it2pf.data.splits import DatasetSplit, validation_folds
from torch_it2pf.training.config import ModelConfig, SelectConfig
from torch_it2pf.training.evaluation import part_metrics
from torch_it2pf.training.prepared import PreparedData

__all__ = ["SelectConfig", "select_model"]


def _fit(spec: ModelConfig, data: PreparedData):
    from torch_it2pf.training.trainer import fit_model  # the trainer imports this module

    return fit_model(spec, data, progress=False)


def select_model(
    spec: ModelConfig, data: PreparedData, config: SelectConfig, log: Callable[[str], None] = print
) -> tuple[ModelConfig, dict]:
    """The best candidate by validation inside ``data``'s training part.

    Args:
        spec: the model as configured; each candidate overrides some of its fields.
        data: the prepared run data; only its ``train`` part is read.
        config: candidates and folds.
        log: progress messages.

    Returns:
        ``(chosen spec, report)`` with ``report = {"chosen", "folds", "scores": {label:
        {"geomean_rmse", "fold_rmse"}}}``.

    Raises:
        ValueError: with no candidates, or a training part too short to fold.
    """
    if not config.candidates:
        raise ValueError("select.candidates is empty: give at least one candidate")
    inner = DatasetSplit(
        data.split.train, in_time=data.split.in_time, gap_frames=data.split.gap_frames
    )  # no val, no test
    folds = validation_folds(
        inner,
        data.fps,
        folds=config.folds,
        fraction=config.validation,
        seed=config.seed,
        gap_s=config.gap_s,
    )
    scores = {}
    for label, overrides in config.candidates.items():
        candidate = ModelConfig(spec.name, {**spec.params, **overrides})
        fold_rmse = []
        for fold in folds:
            fold_data = data.with_split(dataclasses.replace(fold, test=fold.val, val=()))
            model = _fit(candidate, fold_data)
            metrics = part_metrics(
                model, fold_data.part("test"), fold_data.dt, fold_data.output_names
            )
            fold_rmse.append(float(metrics["mean_axis_rmse"]))
        geomean = math.exp(float(np.mean(np.log(fold_rmse))))
        scores[label] = {"geomean_rmse": geomean, "fold_rmse": fold_rmse}
        log(f"select: {label} {geomean:.5g} over {len(folds)} fold(s)")
    chosen = min(scores, key=lambda k: scores[k]["geomean_rmse"])
    report = {"chosen": chosen, "folds": [f.describe(data.fps) for f in folds], "scores": scores}
    return ModelConfig(spec.name, {**spec.params, **config.candidates[chosen]}), report
