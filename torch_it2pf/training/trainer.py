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
  with ``select``, also the candidates' validation scores and the one chosen
  (:mod:`torch_it2pf.training.selection`: folds inside the training part only);
* ``plots/`` - predicted vs actual on the first test episode and, for models with GP membership
  functions, the FOUs.

A run is written as a unit: everything goes into a temporary sibling directory that replaces
``output_dir`` in one atomic rename at the end, so a failed or killed run leaves the previous run
whole and never a new checkpoint beside old metrics. A lock file ``.NAME.lock`` beside
``output_dir`` makes a second run into the same directory fail at once instead of both reporting
success. Data (every split part) and the output location are checked before the fit.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from torch import nn

from torch_it2pf._checkpoint import process_alive, replace_directory, temporary_sibling
from torch_it2pf.models import GPIT2PFL
from torch_it2pf.registry import config_class, make_model, model_name
from torch_it2pf.training.config import ModelConfig, TrainConfig, config_to_dict
from torch_it2pf.training.evaluation import part_metrics, predict_part
from torch_it2pf.training.plots import plot_membership, plot_predictions
from torch_it2pf.training.prepared import PreparedData, prepare_data
from torch_it2pf.training.selection import select_model

__all__ = [
    "RUN_FILES",
    "TrainResult",
    "check_output_dir",
    "evaluate_parts",
    "fit_model",
    "slug",
    "train",
    "weights_by_name",
    "write_json",
    "write_plots",
]

#: what :func:`train` writes; a directory holding anything else is never replaced
RUN_FILES = ("checkpoint", "train_config.json", "metrics.json", "plots")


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
    if isinstance(params.get("antecedent_weights"), dict):
        params["antecedent_weights"] = weights_by_name(
            params["antecedent_weights"], data.input_names
        )
    if "progress" in {f.name for f in dataclasses.fields(config_class(spec.name))}:
        params.setdefault("progress", progress)
    model = make_model(spec.name, **params)
    train_part = data.part("train")
    model.fit(train_part.x, train_part.y, data.dt, train_part.episode_index)
    model.metadata = data.metadata(model_name(model))
    return model


def weights_by_name(weights: dict, names: list[str]) -> list:
    """GP-IT2PFL's ``antecedent_weights`` given as ``{input column name: weight}`` (as the
    checkpoint's ``input_names`` spell them; the columns not named keep weight 1), as the list
    in input order that :class:`~torch_it2pf.models.GPIT2PFLConfig` takes.

    Raises:
        ValueError: a name that is not an input column, or one that names several.
    """
    unknown = sorted(set(weights) - set(names))
    if unknown:
        raise ValueError(f"antecedent_weights names {unknown}, not input columns; inputs: {names}")
    repeated = sorted({n for n in weights if names.count(n) > 1})
    if repeated:
        raise ValueError(
            f"antecedent_weights: {repeated} name several input columns ({names}); give one "
            "weight per column as a list, in input order"
        )
    return [weights.get(name, 1.0) for name in names]


def evaluate_parts(model: nn.Module, data: PreparedData) -> dict[str, dict[str, float]]:
    """:func:`~torch_it2pf.training.evaluation.part_metrics` of every non-empty part."""
    return {
        name: part_metrics(model, data.part(name), data.dt, data.output_names)
        for name in ("train", "val", "test")
        if data.split.part(name)
    }


def write_plots(
    models: dict[str, nn.Module], data: PreparedData, directory: Path, part: str = "test"
) -> list[Path]:
    """Predictions of ``models`` on the first episode of ``part`` (train if it is empty), and
    the FOUs of the models with GP membership functions; returns the files written."""
    chosen = data.part(part) if data.split.part(part) else data.part("train")
    piece = chosen.pieces()[0]
    episode = chosen.segments[0].episode
    x, y = chosen.x[piece], chosen.y[piece]
    sub = dataclasses.replace(
        chosen, x=x, y=y, episode_index=chosen.episode_index[piece], segments=chosen.segments[:1]
    )
    predictions = {label: predict_part(m, sub, data.dt)[0] for label, m in models.items()}
    files = [
        plot_predictions(
            y,
            predictions,
            data.output_names,
            data.dt,
            directory / f"predictions_episode{episode}.png",
            f"episode {episode}: actual vs predicted",
        )
    ]
    for label, model in models.items():
        if isinstance(model, GPIT2PFL) and model.config.membership == "gp":
            files.append(
                plot_membership(
                    model,
                    x,
                    data.dt,
                    directory / f"membership_{slug(label)}_episode{episode}.png",
                    f"{label}: membership FOU per rule, episode {episode}",
                )
            )
    return files


def check_output_dir(path: str | Path, overwrite: bool) -> Path:
    """Requires ``path`` to be new, empty, or (with ``overwrite``) a run :func:`train` wrote.

    Raises:
        ValueError: ``path`` is a file; it is a non-empty directory and ``overwrite`` is false;
            it holds files other than a run's (never replaced, even with ``overwrite``).
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output_dir {out} is a file; give a directory")
    entries = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    foreign = [name for name in entries if name not in RUN_FILES]
    if foreign:
        raise ValueError(
            f"output_dir {out} holds files that are not an it2pf-train run "
            f"({', '.join(foreign[:5])}); choose another --output_dir"
        )
    if entries and not overwrite:
        raise ValueError(
            f"output_dir {out} already holds a run; pass --overwrite to replace it "
            f"or choose another --output_dir"
        )
    return out


@contextlib.contextmanager
def _run_lock(out: Path) -> Iterator[None]:
    """Holds ``.NAME.lock`` beside ``out``; another live holder makes it raise ValueError."""
    out.parent.mkdir(parents=True, exist_ok=True)
    lock = out.parent / f".{out.name}.lock"
    mine = out.parent / f".{out.name}.lock-{os.getpid()}"
    mine.write_text(str(os.getpid()))
    try:
        for _ in range(2):
            try:
                os.link(mine, lock)  # atomic, and the lock never exists without its pid
                break
            except FileExistsError:
                try:
                    pid = int(lock.read_text())
                except (OSError, ValueError):
                    pid = 0
                if pid and process_alive(pid):
                    raise ValueError(
                        f"another run (process {pid}) is writing {out}; wait for "
                        f"it or choose another --output_dir"
                    ) from None
                lock.unlink(missing_ok=True)  # left by a run that was killed
        else:
            raise ValueError(f"cannot take the lock {lock} of {out}")
    finally:
        mine.unlink()
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def train(
    config: TrainConfig,
    log: Callable[[str], None] = print,
    data: PreparedData | None = None,
    *,
    replace: bool = True,
) -> TrainResult:
    """Fits ``config.model`` on the dataset and writes checkpoint, config, metrics and plots.

    Args:
        config: what to train on and how.
        log: receives the progress lines.
        data: ``prepare_data(config)`` when the caller has it already (several models on one
            dataset); it must come from the same data fields of ``config``.
        replace: replace an existing run in ``config.output_dir`` (as a whole, once the new one
            is complete); ``it2pf-train`` passes ``config.overwrite``.

    Raises:
        ValueError: on any data or config problem (see :func:`prepare_data`), an output_dir that
            is a file, holds other files, holds a run and ``replace`` is false, or another run
            writing into it; all before the fit.
    """
    out = Path(config.output_dir)
    with _run_lock(out):
        check_output_dir(out, replace)  # again under the lock: a run may have just finished
        data = prepare_data(config) if data is None else data
        log(data.source.describe())
        log(data.split.describe(data.fps))
        log(
            f"input {data.input_names} -> output {data.output_names}, "
            f"{len(data.part('train'))} training samples"
        )
        spec, selection = config.model, None
        if config.select is not None:
            spec, selection = select_model(config.model, data, config.select, log)
            log(f"select: chose {selection['chosen']!r}")
        model = fit_model(spec, data, config.progress)
        if selection is not None:
            model.metadata["selection"] = selection
        name = model_name(model)
        stage = temporary_sibling(out)
        try:
            model.save(stage / "checkpoint")
            resolved = dataclasses.replace(
                config, overwrite=False, model=ModelConfig(name, config_to_dict(model.config))
            )
            write_json(stage / "train_config.json", config_to_dict(resolved))
            metrics = {
                "model": name,
                "dataset": data.source.describe(),
                "split": data.split.describe(data.fps),
                "output_names": data.output_names,
                **({"selection": selection} if selection else {}),
                **evaluate_parts(model, data),
            }
            write_json(stage / "metrics.json", metrics)
            if config.plots:
                write_plots({name: model}, data, stage / "plots")
            replace_directory(stage, out)
        finally:
            if stage.exists():
                shutil.rmtree(stage)
    for part in ("train", "val", "test"):
        if part in metrics:
            log(
                f"{part}: mean axis RMSE {metrics[part]['mean_axis_rmse']:.4g}, per axis "
                + ", ".join(f"{n} {metrics[part][f'rmse_{n}']:.4g}" for n in data.output_names)
            )
    checkpoint = out / "checkpoint"
    log(f"wrote {checkpoint} and metrics to {out}")
    return TrainResult(model, data, metrics, out, checkpoint)
