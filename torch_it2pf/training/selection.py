"""Model selection inside the training part: candidates scored on validation folds only.

``it2pf-train --select.candidates '{"rules 4": {"n_rules": 4}, "rules 8": {}}'`` (or a ``"select"``
block in a config file) fits every candidate (the model spec with the candidate's field overrides)
on validation folds carved from the *training* episodes
(:func:`~torch_it2pf.data.splits.validation_folds`: leave one training episode out, up to ``folds``
times; a single training episode is split in time with a gap) and keeps the one with the lowest
geometric mean of the folds' mean-axis RMSE (every fold's relative error counts alike). A fold whose
training rows hold a constant input column (a start-of-episode context shared by all its episodes,
say) cannot be fitted by any candidate: it is skipped, logged and listed in the report, and
selection fails with the columns named when no fold is left. The folds never contain a validation or
test frame of the run's split: a fold's split is rebuilt with empty ``val`` and ``test`` parts
before anything is fitted or scored, so no choice reads the held-out parts. The chosen model is then
fitted on the whole training part."""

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
        ``(chosen spec, report)`` with ``report = {"chosen", "folds", "skipped_folds",
        "scores": {label: {"geomean_rmse", "fold_rmse"}}}``.

    Raises:
        ValueError: with no candidates, a training part too short to fold, or no fold
            without a constant input column.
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
    usable, skipped, constant_names = [], [], {}
    for fold in folds:
        fold_data = data.with_split(dataclasses.replace(fold, test=fold.val, val=()))
        constant = fold_data.constant_inputs()
        if constant:
            constant_names.update(dict.fromkeys(constant))
            skipped.append(fold.describe(data.fps))
            log(f"select: skipping fold {skipped[-1]}: {constant} constant in its training rows")
        else:
            usable.append((fold, fold_data))
    if not usable:
        raise ValueError(
            f"select: input(s) {list(constant_names)} are constant in the training rows of "
            f"every validation fold ({skipped}); a context feature that does not vary between "
            "those episodes cannot be fitted: give more training episodes or drop the input"
        )
    scores = {}
    for label, overrides in config.candidates.items():
        candidate = ModelConfig(spec.name, {**spec.params, **overrides})
        fold_rmse = []
        for _, one_fold in usable:
            model = _fit(candidate, one_fold)
            metrics = part_metrics(model, one_fold.part("test"), one_fold.dt, one_fold.output_names)
            fold_rmse.append(float(metrics["mean_axis_rmse"]))
        geomean = math.exp(float(np.mean(np.log(fold_rmse))))
        scores[label] = {"geomean_rmse": geomean, "fold_rmse": fold_rmse}
        log(f"select: {label} {geomean:.5g} over {len(usable)} fold(s)")
    chosen = min(scores, key=lambda k: scores[k]["geomean_rmse"])
    report = {
        "chosen": chosen,
        "folds": [fold.describe(data.fps) for fold, _ in usable],
        "skipped_folds": skipped,
        "scores": scores,
    }
    return ModelConfig(spec.name, {**spec.params, **config.candidates[chosen]}), report
