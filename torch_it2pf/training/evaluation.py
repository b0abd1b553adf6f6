"""Metrics of a fitted model on a split part, and the Table I-style comparison table.

Per part: the per-axis RMSE, their mean (Table I's number) and eq 24
(:func:`torch_it2pf.metrics.regression_metrics`); angle axes (element names such as ``theta``,
``roll``, see :func:`is_angle`) also in degrees, ``rmse_<axis>_deg``; and, for fuzzy models, the
mean width of the footprint of uncertainty, ``mean(UMF - LMF)`` over samples and rules.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from torch_it2pf.metrics import mean_fou_width, regression_metrics
from torch_it2pf.models import Prediction
from torch_it2pf.training.prepared import Part

__all__ = [
    "ANGLE_NAMES",
    "comparison_table",
    "is_angle",
    "part_metrics",
    "predict_part",
    "prediction_metrics",
]

ANGLE_NAMES = ("roll", "pitch", "yaw", "theta", "angle", "jaw", "gripper")


def is_angle(label: str) -> bool:
    """Whether an output column (by its element name) is an angle in radians."""
    name = label.rsplit(".", 1)[-1].lower()
    return any(name == a or name.endswith(f"_{a}") for a in ANGLE_NAMES)


def predict_part(model: nn.Module, part: Part, dt: float) -> tuple[np.ndarray, Prediction | None]:
    """Predictions ``(N, p)`` on a part and, for models with a type-2 interval, the full
    :class:`~torch_it2pf.protocol.Prediction` (firing interval, rule outputs)."""
    if len(part) == 0:
        raise ValueError("cannot predict on an empty split part")
    with torch.no_grad():
        details = model.predict(part.x, dt, part.episode_index, details=True)
    return details.y.numpy(), details if model.has_interval else None


def prediction_metrics(
    y_true: np.ndarray,
    y_pred: np.ndarray,
    names: list[str],
    firing: tuple[object, object] | None = None,
) -> dict[str, float]:
    """RMSE summaries (module docstring) of ``(N, p)`` predictions keyed by output ``names``;
    ``firing = (lower, upper)``, each ``(N, l)``, adds the mean FOU width."""
    out = regression_metrics(y_true, y_pred, axes=tuple(names))
    for name in names:
        if is_angle(name):
            out[f"rmse_{name}_deg"] = math.degrees(out[f"rmse_{name}"])
    if firing is not None:
        out["mean_fou_width"] = mean_fou_width(*firing)
    out["n_samples"] = int(np.shape(y_true)[0])
    return out


def part_metrics(model: nn.Module, part: Part, dt: float, names: list[str]) -> dict[str, float]:
    """:func:`prediction_metrics` of ``model`` on ``part``."""
    y_pred, details = predict_part(model, part, dt)
    firing = None if details is None else (details.firing_lower, details.firing_upper)
    return prediction_metrics(part.y, y_pred, names, firing)


def comparison_table(
    results: dict[str, dict[str, float]], names: list[str], precision: int = 4
) -> str:
    """Markdown table: one row per metric (per-axis RMSE, mean, eq 24, FOU width), one column
    per model, as in the paper's Table I.

    Args:
        results: ``{model label: part_metrics(...)}``.
        names: the output names the metrics are keyed by.
    """
    rows = [(f"RMSE {n}" + (" (rad)" if is_angle(n) else ""), f"rmse_{n}") for n in names]
    rows += [(f"RMSE {n} (deg)", f"rmse_{n}_deg") for n in names if is_angle(n)]
    rows += [
        ("mean axis RMSE (Table I)", "mean_axis_rmse"),
        ("RMSE eq 24", "rmse_eq24"),
        ("mean FOU width", "mean_fou_width"),
    ]
    labels = list(results)
    lines = ["| metric | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for title, key in rows:
        if not any(key in r for r in results.values()):
            continue
        cells = [f"{results[m][key]:.{precision}g}" if key in results[m] else "-" for m in labels]
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
