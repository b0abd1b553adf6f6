"""``it2pf-eval`` as a function: one or more checkpoints on a dataset split, Table I-style.

:func:`evaluate` loads the checkpoints (:func:`torch_it2pf.registry.load_model`), prepares the
data that the first one records (dataset, selections, derived features, split; each can be
overridden), checks that every model fits it, and writes into ``config.output_dir``:

* ``results.md`` - the comparison table (per-axis RMSE, mean, eq 24, FOU width; one column per
  model), also printed;
* ``results.json`` - the same numbers per model, with the dataset and the split;
* ``plots/`` - actual vs predicted (all models) on the first episode of the part, and the FOU per
  rule of every GP-IT2PFL-family model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from torch import nn

from torch_it2pf.registry import load_model, model_name
from torch_it2pf.training.config import EvalConfig
from torch_it2pf.training.evaluation import comparison_table, part_metrics
from torch_it2pf.training.prepared import PreparedData, config_from_metadata, prepare_data
from torch_it2pf.training.trainer import write_json, write_plots

__all__ = ["EvalResult", "evaluate"]


@dataclass
class EvalResult:
    """Metrics per model label, the markdown table and where they were written."""

    results: dict[str, dict[str, float]]
    table: str
    data: PreparedData
    output_dir: Path


def _labels(config: EvalConfig, models: list[nn.Module]) -> list[str]:
    if config.labels is not None:
        return list(config.labels)
    labels = [model_name(m) for m in models]
    if len(set(labels)) < len(labels):
        labels = [
            f"{label} ({Path(path).resolve().parent.name})"
            for label, path in zip(labels, config.checkpoints, strict=True)
        ]
    if len(set(labels)) < len(labels):
        raise ValueError(f"checkpoint labels {labels} are not unique; give --labels a,b,...")
    return labels


def evaluate(config: EvalConfig, log: Callable[[str], None] = print) -> EvalResult:
    """Evaluates ``config.checkpoints`` on ``config.part`` and writes table, JSON and plots.

    Raises:
        ValueError: on a bad checkpoint, data that the models do not fit, or an empty part.
    """
    models = [load_model(path) for path in config.checkpoints]
    data = prepare_data(*config_from_metadata(models[0].metadata, config))
    n, p = len(data.input_names), len(data.output_names)
    for path, model in zip(config.checkpoints, models, strict=True):
        if (model.n_inputs, model.n_outputs) != (n, p):
            raise ValueError(
                f"checkpoint {path} maps {model.n_inputs} inputs to "
                f"{model.n_outputs} outputs, the selected data has {n} -> {p}"
            )
        if abs(model.dt - data.dt) > 1e-9 * data.dt:
            raise ValueError(
                f"checkpoint {path} was fitted at dt = {model.dt} s, the dataset "
                f"runs at {data.fps:g} fps (dt = {data.dt} s)"
            )
    if not data.split.part(config.part):
        raise ValueError(
            f"empty split: the {config.part} part has no episodes "
            f"({data.split.describe(data.fps)}); choose --part or --split.*"
        )
    log(data.source.describe())
    log(data.split.describe(data.fps))
    labels = _labels(config, models)
    part = data.part(config.part)
    results = {
        label: part_metrics(model, part, data.dt, data.output_names)
        for label, model in zip(labels, models, strict=True)
    }
    table = comparison_table(results, data.output_names)
    out = Path(config.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    heading = f"{config.part} part of {data.source.describe()}; {data.split.describe(data.fps)}"
    (out / "results.md").write_text(f"{heading}\n\n{table}\n")
    write_json(
        out / "results.json",
        {
            "dataset": data.source.describe(),
            "split": data.split.describe(data.fps),
            "part": config.part,
            "output_names": data.output_names,
            "checkpoints": dict(zip(labels, config.checkpoints, strict=True)),
            "results": results,
        },
    )
    if config.plots:
        write_plots(dict(zip(labels, models, strict=True)), data, out / "plots", config.part)
    log(table)
    return EvalResult(results, table, data, out)
