"""Evaluation metrics of the paper and a results-table formatter (Table I).

Two RMSE summaries are in use and they differ:

* :func:`rmse_eq24` is eq 24, ``sqrt(1/N sum_i ||y_i - y_hat_i||^2)``: the norm sums over the
  ``p`` axes, so it equals ``sqrt(sum_k RMSE_k^2)``, the root of the summed per-axis MSEs.
* :func:`mean_axis_rmse` is what Table I reports, "the average of the x, y and z-axis" errors:
  ``1/p sum_k RMSE_k``. It is at most ``rmse_eq24 / sqrt(p)`` (equality when all axes err equally).

:func:`rmse_per_axis` gives the ``RMSE_k``; :func:`rmse` picks one of the three by name.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ._validation import as_float_tensor, check_matrix

__all__ = [
    "mean_axis_rmse",
    "mean_fou_width",
    "regression_metrics",
    "results_json",
    "results_table",
    "rmse",
    "rmse_eq24",
    "rmse_per_axis",
]


def _pair(a: object, b: object, names: tuple[str, str]) -> tuple[Tensor, Tensor]:
    a_t = as_float_tensor(a, names[0], torch.float64)
    b_t = as_float_tensor(b, names[1], torch.float64)
    check_matrix(a_t, names[0])
    check_matrix(b_t, names[1])
    if a_t.shape != b_t.shape:
        raise ValueError(
            f"{names[0]} and {names[1]} must have the same shape, got "
            f"{tuple(a_t.shape)} and {tuple(b_t.shape)}"
        )
    return a_t, b_t


def rmse_per_axis(y_true: object, y_pred: object) -> Tensor:
    """Per-axis RMSE ``(p,)`` of ``y_true, y_pred (N, p)``.

    ``sqrt(1/N sum_i (y_ik - yhat_ik)^2)`` for each axis k.
    """
    y, y_hat = _pair(y_true, y_pred, ("y_true", "y_pred"))
    return (y - y_hat).pow(2).mean(dim=0).sqrt()


def rmse_eq24(y_true: object, y_pred: object) -> float:
    """Eq 24: ``sqrt(1/N sum_i ||y_i - y_hat_i||^2)`` over ``(N, p)`` samples."""
    return math.sqrt(float(rmse_per_axis(y_true, y_pred).pow(2).sum()))


def mean_axis_rmse(y_true: object, y_pred: object) -> float:
    """Table I's metric: the mean over the ``p`` axes of the per-axis RMSE."""
    return float(rmse_per_axis(y_true, y_pred).mean())


_REDUCTIONS = {"eq24": rmse_eq24, "mean_axis": mean_axis_rmse, "per_axis": rmse_per_axis}


def rmse(y_true: object, y_pred: object, reduction: str = "eq24") -> float | Tensor:
    """RMSE of ``(N, p)`` predictions; ``reduction`` is ``"eq24"``, ``"mean_axis"`` or
    ``"per_axis"`` (see the module docstring)."""
    if reduction not in _REDUCTIONS:
        raise ValueError(f"reduction must be one of {list(_REDUCTIONS)}, got {reduction!r}")
    return _REDUCTIONS[reduction](y_true, y_pred)


def mean_fou_width(lower: object, upper: object) -> float:
    """Mean width ``mean(upper - lower)`` of the footprint of uncertainty.

    Args:
        lower: ``(N, l)`` lower membership grades (LMF, eq 19) of ``N`` points for ``l`` rules.
        upper: ``(N, l)`` upper membership grades (UMF, eq 18); ``lower <= upper`` is required.
    """
    lmf, umf = _pair(lower, upper, ("lower", "upper"))
    if bool((lmf > umf).any()):
        raise ValueError(
            f"lower exceeds upper in {int((lmf > umf).sum())} entries: LMF <= UMF must hold"
        )
    return float((umf - lmf).mean())


def regression_metrics(
    y_true: object, y_pred: object, axes: tuple[str, ...] = ("x", "y", "z")
) -> dict[str, float]:
    """All RMSE summaries of ``(N, p)`` predictions as ``{"rmse_<axis>", "mean_axis_rmse",
    "rmse_eq24"}``, with ``axes`` naming the ``p`` columns."""
    per_axis = rmse_per_axis(y_true, y_pred)
    if len(axes) != per_axis.numel():
        raise ValueError(f"axes names {len(axes)} columns, the data has {per_axis.numel()}")
    out = {f"rmse_{name}": float(v) for name, v in zip(axes, per_axis, strict=True)}
    out["mean_axis_rmse"] = float(per_axis.mean())
    out["rmse_eq24"] = float(per_axis.pow(2).sum().sqrt())
    return out


def results_json(
    rows: dict[str, dict[str, object]], axes: tuple[str, ...] = ("x", "y", "z")
) -> dict[str, dict[str, float]]:
    """JSON-friendly copy of ``{model: {metric: value}}``: plain floats, and a vector-valued
    metric (tensor, array, list of length ``len(axes)``) split into ``"<metric>_<axis>"``."""
    out: dict[str, dict[str, float]] = {}
    for model, metrics in rows.items():
        flat: dict[str, float] = {}
        for name, value in metrics.items():
            values = torch.as_tensor(value, dtype=torch.float64).flatten()
            if values.numel() == 1:
                flat[name] = float(values)
            elif values.numel() == len(axes):
                flat.update({f"{name}_{a}": float(v) for a, v in zip(axes, values, strict=True)})
            else:
                raise ValueError(
                    f"metric {name!r} of {model!r} has {values.numel()} values; "
                    f"expected 1 or one per axis {axes}"
                )
        out[model] = flat
    return out


def results_table(
    rows: dict[str, dict[str, object]], axes: tuple[str, ...] = ("x", "y", "z"), precision: int = 4
) -> str:
    """Markdown table, one row per model and one column per metric (see :func:`results_json`);
    a metric a model lacks is shown as ``-``."""
    flat = results_json(rows, axes)
    columns = list(dict.fromkeys(name for metrics in flat.values() for name in metrics))
    lines = ["| model | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for model, metrics in flat.items():
        cells = [f"{metrics[c]:.{precision}g}" if c in metrics else "-" for c in columns]
        lines.append(f"| {model} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
