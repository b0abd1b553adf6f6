"""Gradient tuning of GP-IT2PFL hyperparameters: the differentiable validation objective.

The objective (:func:`tuning_objective`) is the validation MSE, in output z-score units (so every
output axis counts alike, metres and radians), of a model whose consequents H are re-fitted by the
unrolled, differentiable RLS-DFF (eq 12-14) on the training sequence with the current
hyperparameters, then evaluated through the GP firing interval (eq 18-19, factors recomputed) and
the soft type reducer (eq 21-23 with soft min/max). Gradients reach every tuned hyperparameter
(:data:`TUNABLE`): the confidence coefficient alpha, the GP kernel variance, length scale and noise
std (per rule), the FCM exponent chi (prior mean, observed grades and RLS weights), beta0, beta*
and the prior scale delta of the RLS, and the soft temperature. All are stored raw (softplus /
sigmoid), so every step stays valid.

Several folds (each validating on other held-out episodes) give cross-validation; the objective is
then the geometric mean of the folds' MSEs. Episodes differ in how predictable they are (fold MSEs
differ by up to 4x on the shipped hand-foot data): under the arithmetic mean the hardest episode
dominates, and the tuned chi went the wrong way for the test episode in 2 of the 5 choices of it
on ``hand_foot_ball``; the geometric mean weighs every fold's relative improvement alike, and
lowered the test error for all 5 (``trainers/README.md``).

Held fixed: the input/output scaling, the FCM centres and the GP observation points. The
kinematics and regressors do not depend on any tuned value and are computed once (kinematics by
``model.features``, regressors by :func:`tuning_data`). The autograd graph of the unrolled RLS
grows with the sequence (about 0.13 MB per sample for l = 4, D = 28), so the fit sequence may be
subsampled to every k-th sample (``max_fit_samples``); the tuned values are then used unchanged on
the full sequence, where the ones whose effect scales with the sample count (delta's prior weight
relative to the data, forgetting memory in samples) act differently; the tuner reports the
refitted model's RMSE, so the effect is measured rather than assumed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from torch_it2pf.models import GPIT2PFL
from torch_it2pf.models.kinematics import Kinematics
from torch_it2pf.optim import split_global
from torch_it2pf.type_reduction import TypeReducer

__all__ = [
    "FOLD_MEANS",
    "TUNABLE",
    "Tunable",
    "TuningData",
    "applicable_hyperparameters",
    "config_updates",
    "hyperparameters",
    "refit_consequents",
    "tunable_parameters",
    "tuning_data",
    "tuning_objective",
    "use_soft_reducer",
]


class Tunable(NamedTuple):
    """Where a tunable hyperparameter lives in a GP-IT2PFL and what it needs.

    Attributes:
        module: the model's submodule holding it (``membership``, ``rls``, ``type_reducer``).
        raw: the raw ``nn.Parameter`` gradient tuning moves (mapped by softplus or sigmoid).
        config_field: the :class:`~torch_it2pf.models.GPIT2PFLConfig` field the tuned scalar is
            copied into, or None for per-rule values that live only in the state dict.
        needs: ``"gp"`` (the GP membership), ``"soft"`` (the soft type reducer) or None.
    """

    module: str
    raw: str
    config_field: str | None
    needs: str | None


#: The one table of tunable hyperparameters: name (the constrained attribute of ``module``) ->
#: where it lives. The tuner, the reports and the config sync all read it.
TUNABLE = {
    "alpha": Tunable("membership", "raw_alpha", "alpha", "gp"),
    "outputscale": Tunable("membership", "raw_outputscale", None, "gp"),
    "lengthscale": Tunable("membership", "raw_lengthscale", None, "gp"),
    "noise_std": Tunable("membership", "raw_noise_std", None, "gp"),
    "chi": Tunable("membership", "raw_chi", "chi", None),
    "beta0": Tunable("rls", "raw_beta0", "beta0", None),
    "beta_star": Tunable("rls", "raw_beta_star", "beta_star", None),
    "delta": Tunable("rls", "raw_delta", "rls_delta", None),
    "temperature": Tunable("type_reducer", "raw_temperature", "temperature", "soft"),
}
FOLD_MEANS = ("geometric", "arithmetic")


class TuningData(NamedTuple):
    """Precomputed inputs of :func:`tuning_objective`.

    Attributes:
        fit_position: ``(M, n)`` filtered z-scores of the fit sequence (RLS weights, eq 6).
        fit_regressors: ``(M, D)`` regressors Z_i of the fit sequence (eq 11).
        fit_targets: ``(M, p)`` z-scored targets of the fit sequence.
        val_kin: validation kinematics, each ``(V, n)``.
        val_y: ``(V, p)`` validation targets in output units.
        stride: the fit sequence is every ``stride``-th training sample.
    """

    fit_position: Tensor
    fit_regressors: Tensor
    fit_targets: Tensor
    val_kin: Kinematics
    val_y: Tensor
    stride: int


def _check(model: object) -> GPIT2PFL:
    if not isinstance(model, GPIT2PFL):
        raise ValueError(f"gradient tuning needs a GP-IT2PFL model, got {type(model).__name__}")
    model._require_fitted()
    return model


def _targets(model: GPIT2PFL, y: object, n: int, name: str) -> Tensor:
    y_t = torch.as_tensor(np.asarray(y), dtype=model.dtype_)
    if y_t.shape != (n, model.n_outputs):
        raise ValueError(
            f"{name} must be ({n}, {model.n_outputs}) to match its kinematics, got "
            f"{tuple(y_t.shape)}"
        )
    return y_t


def tuning_data(
    model: GPIT2PFL,
    fit_kin: Kinematics,
    fit_y: object,
    val_kin: Kinematics,
    val_y: object,
    max_fit_samples: int | None = None,
) -> TuningData:
    """Regressors and scaled targets of the fit sequence and the validation targets, once.

    Args:
        model: a fitted GP-IT2PFL.
        fit_kin, val_kin: kinematics from ``model.features(x, dt, episode_index)``, ``(N, n)``
            and ``(V, n)`` each (they do not depend on any tuned hyperparameter).
        fit_y, val_y: ``(N, p)`` and ``(V, p)`` targets in output units.
        max_fit_samples: subsample the fit sequence to every ``ceil(N / max)``-th sample.
    """
    model = _check(model)
    n_fit = fit_kin.position.shape[0]
    with torch.no_grad():
        regressors = model.regressor(fit_kin)
        targets = (_targets(model, fit_y, n_fit, "fit_y") - model.output_mean) / model.output_std
    stride = 1 if not max_fit_samples else max(1, math.ceil(n_fit / max_fit_samples))
    val_t = _targets(model, val_y, val_kin.position.shape[0], "val_y")
    return TuningData(
        fit_kin.position[::stride], regressors[::stride], targets[::stride], val_kin, val_t, stride
    )


def use_soft_reducer(model: GPIT2PFL, temperature: float) -> None:
    """Switches the type reducer to ``soft`` at ``temperature`` (kept if already soft)."""
    model = _check(model)
    if model.config.type_reducer != "soft":
        model.type_reducer = TypeReducer("soft", temperature).to(model.dtype_)
        model.config.type_reducer, model.config.temperature = "soft", float(temperature)


def tunable_parameters(model: GPIT2PFL, names: list[str] | None = None) -> dict[str, nn.Parameter]:
    """The raw parameters of the named hyperparameters (default: all that apply).

    Without a soft reducer there is no temperature; a type-1 model has no GP hyperparameters.

    Raises:
        ValueError: on an unknown or inapplicable name.
    """
    model = _check(model)
    applicable = applicable_hyperparameters(model)
    names = applicable if names is None else list(names)
    bad = [n for n in names if n not in applicable]
    if bad:
        raise ValueError(
            f"cannot tune {bad}: tunable here are {applicable} (temperature needs "
            "the soft type reducer, GP terms the gp membership)"
        )
    return {n: getattr(getattr(model, TUNABLE[n].module), TUNABLE[n].raw) for n in names}


def applicable_hyperparameters(model: GPIT2PFL) -> list[str]:
    """The names of :data:`TUNABLE` this model has (no GP terms for a type-1 membership, no
    temperature without the soft reducer)."""
    present = {"gp": model.config.membership == "gp", "soft": model.config.type_reducer == "soft"}
    return [n for n, t in TUNABLE.items() if t.needs is None or present[t.needs]]


def hyperparameters(model: GPIT2PFL) -> dict[str, float | list[float]]:
    """The constrained values of every applicable tunable hyperparameter (for reports)."""
    model = _check(model)
    return {
        n: getattr(getattr(model, TUNABLE[n].module), n).detach().tolist()
        for n in applicable_hyperparameters(model)
    }


def config_updates(model: GPIT2PFL) -> dict[str, float | list[float]]:
    """The :class:`~torch_it2pf.models.GPIT2PFLConfig` fields of the tuned scalar values."""
    values = hyperparameters(model)
    return {
        t.config_field: values[n]
        for n, t in TUNABLE.items()
        if t.config_field is not None and n in values
    }


def _consequents(model: GPIT2PFL, position: Tensor, regressors: Tensor, targets: Tensor) -> Tensor:
    weights = model.grades(position)
    state = model._fit_consequents(regressors, targets, weights, differentiable=True)
    if model.config.rls_mode == "global":
        return split_global(state.H, model.n_rules)
    return state.H


def tuning_objective(
    model: GPIT2PFL, data: TuningData | Sequence[TuningData], fold_mean: str = "geometric"
) -> Tensor:
    """Validation MSE (output z-score units, 0-d) of ``model`` with H re-fitted on the fit data.

    Differentiable in every raw hyperparameter of :data:`TUNABLE` (module docstring).

    Args:
        model: a fitted GP-IT2PFL (its hyperparameters are the variables).
        data: one fold from :func:`tuning_data`, or several (cross-validation).
        fold_mean: how fold MSEs combine: ``geometric`` (``exp(mean_k log MSE_k)``, default)
            or ``arithmetic``.
    """
    model = _check(model)
    if fold_mean not in FOLD_MEANS:
        raise ValueError(f"fold_mean must be one of {FOLD_MEANS}, got {fold_mean!r}")
    folds = [data] if isinstance(data, TuningData) else list(data)
    if not folds:
        raise ValueError("tuning_objective needs at least one fold of TuningData")
    losses = []
    for fold in folds:
        h = _consequents(model, fold.fit_position, fold.fit_regressors, fold.fit_targets)
        prediction = model.infer(fold.val_kin, consequents=h, refactorize=True)
        losses.append(((prediction.y - fold.val_y) / model.output_std).pow(2).mean())
    if len(losses) == 1:
        return losses[0]
    stacked = torch.stack(losses)
    return stacked.log().mean().exp() if fold_mean == "geometric" else stacked.mean()


@torch.no_grad()
def refit_consequents(model: GPIT2PFL, kin: Kinematics, y: object) -> GPIT2PFL:
    """Refreshes the GP factors and re-fits H on kinematics ``kin`` (from ``model.features``)
    and targets ``y (N, p)`` with the current hyperparameters (FCM centres, scaling and GP
    observation points unchanged); returns ``model``."""
    model = _check(model)
    if model.config.membership == "gp":
        model.membership.refresh()
    targets = (
        _targets(model, y, kin.position.shape[0], "y") - model.output_mean
    ) / model.output_std
    weights = model.grades(kin.position)
    model.rls.store_state(model._fit_consequents(model.regressor(kin), targets, weights))
    return model
