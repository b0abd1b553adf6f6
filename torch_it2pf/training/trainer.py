"""``it2pf-train`` as a function: fit one registry model on a LeRobot dataset and write its outputs.

:func:`train` writes into ``config.output_dir``:

* ``checkpoint/`` - the model's ``save`` (``model.safetensors`` + ``config.json``), whose
  ``metadata`` holds ``model_name``, ``input_features`` / ``output_features`` (keys),
  ``input_spec`` / ``output_spec`` (canonical selections), ``input_names`` / ``output_names``
  (element names), ``fps``, ``dt``, ``dataset`` (root, repo_id), ``derived`` (FK features),
  ``split`` (segments) and ``train/val/test_episodes``, ``workspace_bounds`` (per-output
  ``lower``/``upper`` = min/max of the training targets) and ``input_bounds`` (same for inputs);
* ``train_config.json`` - the resolved config, every model field included (re-run it with
  ``--config``);
* ``metrics.json`` - per part (train, val, test): per-axis RMSE, their mean, eq 24, FOU width;
* ``plots/`` - predicted vs actual on the first test episode and, for models with GP membership
  functions, the FOUs.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from torch import nn

from torch_it2pf.models import GPIT2PFL
from torch_it2pf.registry import config_class, make_model, model_name
from torch_it2pf.training.config import ModelConfig, TrainConfig, config_to_dict
from torch_it2pf.training.evaluation import part_metrics, predict_part
from torch_it2pf.training.plots import plot_membership, plot_predictions
from torch_it2pf.training.prepared import PreparedData, prepare_data

__all__ = ["TrainResult", "evaluate_parts", "fit_model", "slug", "train", "write_json",
           "write_plots"]


@dataclass
class TrainResult:
    """What :func:`train` produced: the fitted model, its metrics and where it wrote them."""

    model: nn.Module
    data: PreparedData
    metrics: dict
    output_dir: Path
    checkpoint: Path


def slug(label: str) -> str:
    """A file-name-safe form of a label: ``"GP-IT2PFL tuned"`` -> ``"gp_it2pfl_tuned"``."""
    return re.sub(r"[^A-Za-z0-9]+", "_", label).strip("_").lower()


def write_json(path: str | Path, data: object) -> Path:
    """Writes ``data`` as indented JSON (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


def fit_model(spec: ModelConfig, data: PreparedData, progress: bool = True) -> nn.Module:
    """Builds registry model ``spec.name`` with ``spec.params`` and fits it on the train part;
    its ``metadata`` is set from ``data``."""
    params = dict(spec.params)
    if "progress" in {f.name for f in dataclasses.fields(config_class(spec.name))}:
        params.setdefault("progress", progress)
    model = make_model(spec.name, **params)
    train_part = data.part("train")
    model.fit(train_part.x, train_part.y, data.dt, train_part.episode_index)
    model.metadata = data.metadata(model_name(model))
    return model


def evaluate_parts(model: nn.Module, data: PreparedData) -> dict[str, dict[str, float]]:
    """:func:`~torch_it2pf.training.evaluation.part_metrics` of every non-empty part."""
    return {name: part_metrics(model, data.part(name), data.dt, data.output_names)
            for name in ("train", "val", "test") if data.split.part(name)}


def write_plots(models: dict[str, nn.Module], data: PreparedData, directory: Path,
                part: str = "test") -> list[Path]:
    """Predictions of ``models`` on the first episode of ``part`` (train if it is empty), and
    the FOUs of the models with GP membership functions; returns the files written."""
    chosen = data.part(part) if data.split.part(part) else data.part("train")
    piece = chosen.pieces()[0]
    episode = chosen.segments[0].episode
    x, y = chosen.x[piece], chosen.y[piece]
    sub = dataclasses.replace(chosen, x=x, y=y, episode_index=chosen.episode_index[piece],
                              segments=chosen.segments[:1])
    predictions = {label: predict_part(m, sub, data.dt)[0] for label, m in models.items()}
    files = [plot_predictions(y, predictions, data.output_names, data.dt,
                              directory / f"predictions_episode{episode}.png",
                              f"episode {episode}: actual vs predicted")]
    for label, model in models.items():
        if isinstance(model, GPIT2PFL) and model.config.membership == "gp":
            files.append(plot_membership(model, x, data.dt,
                                         directory / f"membership_{slug(label)}_episode"
                                                     f"{episode}.png",
                                         f"{label}: membership FOU per rule, episode {episode}"))
    return files


def train(config: TrainConfig, log: Callable[[str], None] = print,
          data: PreparedData | None = None) -> TrainResult:
    """Fits ``config.model`` on the dataset and writes checkpoint, config, metrics and plots.

    Args:
        config: what to train on and how.
        log: receives the progress lines.
        data: ``prepare_data(config)`` when the caller has it already (several models on one
            dataset); it must come from the same data fields of ``config``.

    Raises:
        ValueError: on any data or config problem (see :func:`prepare_data`).
    """
    data = prepare_data(config) if data is None else data
    log(data.source.describe())
    log(data.split.describe(data.fps))
    log(f"input {data.input_names} -> output {data.output_names}, "
        f"{len(data.part('train'))} training samples")
    model = fit_model(config.model, data, config.progress)
    name = model_name(model)
    out = Path(config.output_dir)
    checkpoint = model.save(out / "checkpoint")
    resolved = dataclasses.replace(config, model=ModelConfig(name, config_to_dict(model.config)))
    write_json(out / "train_config.json", config_to_dict(resolved))
    metrics = {"model": name, "dataset": data.source.describe(),
               "split": data.split.describe(data.fps), "output_names": data.output_names,
               **evaluate_parts(model, data)}
    write_json(out / "metrics.json", metrics)
    if config.plots:
        write_plots({name: model}, data, out / "plots")
    for part in ("train", "val", "test"):
        if part in metrics:
            log(f"{part}: mean axis RMSE {metrics[part]['mean_axis_rmse']:.4g}, per axis "
                + ", ".join(f"{n} {metrics[part][f'rmse_{n}']:.4g}" for n in data.output_names))
    log(f"wrote {checkpoint} and metrics to {out}")
    return TrainResult(model, data, metrics, out, checkpoint)
