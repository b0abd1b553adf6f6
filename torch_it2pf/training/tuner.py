"""``it2pf-tune`` as a function: gradient tuning of a GP-IT2PFL checkpoint on validation episodes.

:func:`tune` loads the checkpoint and its recorded data (dataset, selections, split) and carves
validation folds out of the training episodes (:func:`~torch_it2pf.data.splits.validation_folds`:
leave one episode out, up to ``folds`` times; one training episode is split in time). It switches
the model to the soft type reducer, moves hyperparameters that sit on a closed end of their domain
(``beta* = 0`` or ``beta0 = 1``: infinite raw values, no gradient) just inside it, and runs Adam on
the raw hyperparameters against the folds' (geometric-mean)
:func:`~torch_it2pf.training.tuning.tuning_objective`, keeping the best iterate. The tuned model
then refits H on the whole training part and is saved with ``report.json``: validation and test
RMSE before and after, the loss history and the hyperparameters. "Validation" RMSE pools the
folds' held-out predictions, each from H fitted on that fold's other episodes (full sequence).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import torch
from tqdm.auto import tqdm

from torch_it2pf.constraints import inverse_softplus
from torch_it2pf.data.splits import validation_folds
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.parallel import parallel_map
from torch_it2pf.registry import load_model
from torch_it2pf.training.config import TuneConfig
from torch_it2pf.training.folds import FoldKinematics, cross_validated
from torch_it2pf.training.prepared import PreparedData, config_from_metadata, prepare_data
from torch_it2pf.training.trainer import write_json, write_plots
from torch_it2pf.training.tuning import (
    TuningData,
    config_updates,
    hyperparameters,
    refit_consequents,
    tunable_parameters,
    tuning_data,
    tuning_objective,
    use_soft_reducer,
)

__all__ = ["TuneResult", "optimize", "tune"]

_OFF_BOUNDARY = 1e-4


@dataclass
class TuneResult:
    """The tuned model, the report written to ``output_dir/report.json`` and the checkpoint."""

    model: GPIT2PFL
    report: dict
    output_dir: Path
    checkpoint: Path


def optimize(
    model: GPIT2PFL,
    data: TuningData | list[TuningData],
    names: list[str] | None = None,
    steps: int = 40,
    lr: float = 0.05,
    progress: bool = False,
    fold_mean: str = "geometric",
) -> dict:
    """Adam on the raw hyperparameters ``names`` (default all applicable) against
    :func:`~torch_it2pf.training.tuning.tuning_objective`; the best iterate is kept.

    Returns:
        ``{"history", "initial_loss", "best_loss", "best_step", "stopped"}``: ``history[i]`` is
        the objective before step ``i`` (the last entry after the final step); ``stopped`` says
        why the loop ended early, or is None.
    """
    params = tunable_parameters(model, names)
    frozen = {p: p.requires_grad for p in model.parameters()}
    for p in model.parameters():
        p.requires_grad_(any(p is q for q in params.values()))
    # Adam moves each raw value by about lr per step. A softplus parameter far above 1 (delta =
    # 1000 has raw ~ 1000) would then change by 0.005 % per step: its rate is scaled by its raw
    # size, so every hyperparameter moves by roughly a fraction lr of its value per step.
    optimizer = torch.optim.Adam(
        [{"params": [p], "lr": lr * max(1.0, float(p.detach().max()))} for p in params.values()]
    )
    history, best, stopped = [], (math.inf, -1, {}), None
    try:
        for step in tqdm(range(steps + 1), desc="tuning", disable=not progress):
            optimizer.zero_grad()
            try:
                loss = tuning_objective(model, data, fold_mean)
            except ValueError as err:  # e.g. a GP covariance that is no longer PD
                stopped = f"step {step}: {err}"
                break
            if not torch.isfinite(loss):
                stopped = f"step {step}: non-finite objective"
                break
            history.append(float(loss.detach()))
            if history[-1] < best[0]:
                best = (history[-1], step, {n: p.detach().clone() for n, p in params.items()})
            if step < steps:
                loss.backward()
                optimizer.step()
    finally:
        for p, flag in frozen.items():
            p.requires_grad_(flag)
    if not history:
        raise ValueError(f"the tuning objective fails at the initial hyperparameters ({stopped})")
    with torch.no_grad():
        for name, value in best[2].items():
            params[name].copy_(value)
    return {
        "history": history,
        "initial_loss": history[0],
        "best_loss": best[0],
        "best_step": best[1],
        "stopped": stopped,
    }


def _restart(
    model: GPIT2PFL,
    data: list[TuningData],
    seed: int,
    *,
    first: int,
    names: list[str] | None,
    steps: int,
    lr: float,
    progress: bool,
    fold_mean: str,
) -> tuple[dict, dict[str, torch.Tensor]]:
    """:func:`optimize` on a copy of ``model``, its raw hyperparameters first perturbed by
    ``0.25 max(1, |raw|) N(0, 1)`` (the scale Adam moves them by; seeded by ``seed``) unless
    ``seed`` is the ``first`` restart's; returns the run's record and the best raw values."""
    model = copy.deepcopy(model)
    params = tunable_parameters(model, names)
    if seed != first:
        gen = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            for parameter in params.values():
                noise = torch.randn(parameter.shape, generator=gen, dtype=parameter.dtype)
                scale = parameter.detach().abs().clamp_min(1.0)
                finite = torch.isfinite(parameter)
                parameter.add_(torch.where(finite, 0.25 * scale * noise, 0.0))
    result = optimize(model, data, names, steps, lr, progress, fold_mean)
    return result, {n: p.detach().clone() for n, p in params.items()}


def _move_off_boundary(model: GPIT2PFL) -> list[str]:
    notes = []
    with torch.no_grad():
        if float(model.rls.beta_star) == 0.0:
            model.rls.raw_beta_star.fill_(inverse_softplus(_OFF_BOUNDARY))
            notes.append(f"beta_star 0 -> {_OFF_BOUNDARY} (off the boundary so it can move)")
        if float(model.rls.beta0) == 1.0:
            model.rls.raw_beta0.fill_(torch.logit(torch.tensor(1.0 - _OFF_BOUNDARY)))
            notes.append(f"beta0 1 -> {1 - _OFF_BOUNDARY}")
    return notes


def _sync_config(model: GPIT2PFL) -> None:
    """Copies the tuned scalar hyperparameters into the config (the per-rule GP values live in
    the state dict)."""
    model.config = GPIT2PFLConfig.from_dict({**model.config.to_dict(), **config_updates(model)})


def tune(
    config: TuneConfig, log: Callable[[str], None] = print, data: PreparedData | None = None
) -> TuneResult:
    """Tunes ``config.checkpoint``; writes the tuned checkpoint, ``report.json`` and plots.

    Args:
        config: the checkpoint and the tuning options.
        log: receives the progress lines.
        data: the checkpoint's prepared data when the caller has it already (the trainer's
            ``TrainResult.data``); by default it is prepared from the checkpoint's metadata.

    Raises:
        ValueError: if the checkpoint is not a GP-IT2PFL model, or on a data/split problem.
    """
    original = load_model(config.checkpoint)
    if not isinstance(original, GPIT2PFL):
        raise ValueError(
            f"it2pf-tune tunes GP-IT2PFL models; {config.checkpoint} holds a {original.kind} model"
        )
    if data is None:
        data = prepare_data(*config_from_metadata(original.metadata, config))
    folds = validation_folds(
        data.split,
        data.fps,
        folds=config.folds,
        fraction=config.validation,
        seed=config.seed,
        gap_s=config.gap_s,
    )
    for fold in folds:
        log(f"fold: {fold.describe(data.fps)}")
    kin = FoldKinematics(original, data, [data.split, *folds])
    before = {"val": cross_validated(original, kin, folds)}
    if data.split.test:
        before["test"] = kin.metrics(original, data.split.test)
    model = copy.deepcopy(original)
    use_soft_reducer(model, config.temperature)
    notes = _move_off_boundary(model)
    initial = hyperparameters(model)
    fold_data = [
        tuning_data(model, *kin.part(f.train), *kin.part(f.val), config.max_fit_samples)
        for f in folds
    ]
    strides = [d.stride for d in fold_data]
    log(f"{len(folds)} fold(s); unrolled RLS on every {strides}-th fit sample")
    restart = partial(
        _restart,
        model,
        fold_data,
        names=config.parameters,
        steps=config.steps,
        lr=config.lr,
        progress=config.progress and config.restarts == 1,
        fold_mean=config.fold_mean,
        first=config.seed,
    )
    seeds = [config.seed + k for k in range(config.restarts)]
    runs = parallel_map(restart, seeds, config.ray)
    best = min(range(len(runs)), key=lambda k: runs[k][0]["best_loss"])
    result, values = runs[best]
    with torch.no_grad():
        for name, parameter in tunable_parameters(model, config.parameters).items():
            parameter.copy_(values[name])
    if config.restarts > 1:
        result["restarts"] = [run[0]["best_loss"] for run in runs]
        result["best_restart"] = best
        log(f"{config.restarts} restarts, best objectives {result['restarts']}: kept {best}")
    after = {"val": cross_validated(model, kin, folds)}
    gain = 1.0 - after["val"]["mean_axis_rmse"] / before["val"]["mean_axis_rmse"]
    kept = gain >= config.min_improvement
    if not kept:  # validation says the tuned values do not generalise: keep the original ones
        notes.append(
            f"tuning changed the validation RMSE by {-100 * gain:+.1f} % (needs "
            f"-{100 * config.min_improvement:.1f} %): kept the untuned model"
        )
        model, after["val"] = copy.deepcopy(original), before["val"]
    else:
        refit_consequents(model, *kin.part(data.split.train))
        _sync_config(model)
    model.metadata = {
        **original.metadata,
        "tuned": {
            "validation_episodes": [f.episodes("val") for f in folds],
            "steps": config.steps,
            "lr": config.lr,
            "fit_strides": strides,
            "fold_mean": config.fold_mean,
            "kept": kept,
        },
    }
    if data.split.test:
        after["test"] = kin.metrics(model, data.split.test)
    out = Path(config.output_dir)
    checkpoint = model.save(out / "checkpoint")
    report = {
        "checkpoint": str(config.checkpoint),
        "folds": [f.describe(data.fps) for f in folds],
        "fit_strides": strides,
        "notes": notes,
        "kept_tuned": kept,
        **result,
        "hyperparameters_before": initial,
        "hyperparameters_after": hyperparameters(model),
        "before": before,
        "after": after,
        "output_names": data.output_names,
    }
    write_json(out / "report.json", report)
    if config.plots:
        write_plots({"before": original, "tuned": model}, data, out / "plots")
    for part in after:
        log(
            f"{part}: mean axis RMSE {before[part]['mean_axis_rmse']:.4g} -> "
            f"{after[part]['mean_axis_rmse']:.4g}"
        )
    log(
        f"objective {result['initial_loss']:.4g} -> {result['best_loss']:.4g} (best step "
        f"{result['best_step']} of {config.steps}); wrote {checkpoint}"
    )
    return TuneResult(model, report, out, checkpoint)
