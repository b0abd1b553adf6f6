"""What an exported predictor records about its model and data, gathered from a fitted model.

The trainer stores facts about the data in ``model.metadata`` (a JSON dict saved with the
checkpoint, read through :func:`torch_it2pf.metadata.read_metadata`). The export uses these keys,
all optional:

* ``input_features``, ``output_features``: LeRobot feature keys (a string or a list of strings),
  e.g. ``"observation.leader_ee"`` -> ``"observation.follower_ee"``;
* ``input_names``, ``output_names``: element names, one per input/output column;
* ``fps``: the dataset's frame rate (must agree with the model's fitted ``dt``);
* ``input_bounds``, ``workspace_bounds``: per-column ``{"lower": [...], "upper": [...]}`` (also
  accepted: ``{"min": [...], "max": [...]}`` or ``[[lower...], [upper...]]``) of the inputs and of
  the outputs (the assisted limb's workspace).

What is missing comes from the model: ``fps = 1 / dt``, names ``x0, x1, ...`` / ``y0, y1, ...``,
workspace bounds from the training targets' range where the model keeps it (the neural network's
min-max scaling), otherwise infinite bounds with ``bounds_source = "unknown"``.
"""

from __future__ import annotations

import dataclasses
import json
import math

from torch_it2pf.metadata import Bounds, read_metadata

__all__ = ["ExportMetadata", "collect_metadata"]

_INF = math.inf


@dataclasses.dataclass(frozen=True)
class ExportMetadata:
    """Facts an exported predictor carries as TorchScript attributes.

    Attributes:
        model_name: registry name (``gp_it2pfl``, an ablation, ``neural_network``, ...).
        package_version: torch-it2pf version that exported it.
        input_features, output_features: LeRobot feature keys (may be empty).
        input_names: ``n`` element names of the inputs.
        output_names: ``p`` element names of the outputs.
        fps: sample rate the model was fitted at (``1 / dt``).
        input_lower, input_upper: ``n`` input bounds (``-inf``/``inf`` where unknown).
        workspace_lower, workspace_upper: ``p`` output (workspace) bounds.
        bounds_source: where the workspace bounds come from.
        source_json: the model's registry name, config and full ``metadata`` as JSON.
    """

    model_name: str
    package_version: str
    input_features: list[str]
    output_features: list[str]
    input_names: list[str]
    output_names: list[str]
    fps: float
    input_lower: list[float]
    input_upper: list[float]
    workspace_lower: list[float]
    workspace_upper: list[float]
    bounds_source: str
    source_json: str


def _names(names: tuple[str, ...], key: str, width: int, prefix: str) -> list[str]:
    if not names:
        return [f"{prefix}{i}" for i in range(width)]
    if len(names) != width:
        raise ValueError(
            f"metadata[{key!r}] has {len(names)} names but the model has {width} "
            f"columns: {list(names)}"
        )
    return list(names)


def _bounds(bounds: Bounds | None, key: str, width: int) -> tuple[list[float], list[float]] | None:
    if bounds is None:
        return None
    if len(bounds.lower) != width:
        raise ValueError(
            f"metadata[{key!r}] must give {width} lower and upper bounds, got "
            f"{len(bounds.lower)} and {len(bounds.upper)}"
        )
    return list(bounds.lower), list(bounds.upper)


def collect_metadata(
    model_name: str,
    config: dict,
    metadata: dict,
    n_inputs: int,
    n_outputs: int,
    dt: float,
    target_range: tuple[list[float], list[float]] | None = None,
) -> ExportMetadata:
    """Builds the :class:`ExportMetadata` of a fitted model.

    Args:
        model_name: the model's registry name.
        config: its config as a JSON-friendly dict.
        metadata: its ``metadata`` dict (see the module docstring for the keys read).
        n_inputs, n_outputs: its input and output widths ``n``, ``p``.
        dt: its fitted sample time in s.
        target_range: ``(min, max)`` of the training targets, if the model keeps them.

    Raises:
        ValueError: if a metadata entry has the wrong type or length, or ``fps`` disagrees with
            ``dt``.
    """
    from torch_it2pf import __version__

    fps = 1.0 / dt
    record = read_metadata(metadata)
    if record.fps is not None and not math.isclose(record.fps, fps, rel_tol=1e-6):
        raise ValueError(
            f"metadata['fps'] = {record.fps} disagrees with the model's fitted "
            f"dt = {dt} s (fps {fps:.6g})"
        )
    inputs = _bounds(record.input_bounds, "input_bounds", n_inputs)
    workspace = _bounds(record.workspace_bounds, "workspace_bounds", n_outputs)
    source = "metadata"
    if workspace is None:
        workspace = target_range
        source = "training targets" if target_range is not None else "unknown"
    unknown_in, unknown_out = (
        ([-_INF] * n_inputs, [_INF] * n_inputs),
        ([-_INF] * n_outputs, [_INF] * n_outputs),
    )
    inputs = inputs or unknown_in
    workspace = workspace or unknown_out
    source_json = json.dumps(
        {"model_name": model_name, "config": config, "metadata": metadata}, sort_keys=True
    )
    return ExportMetadata(
        model_name=model_name,
        package_version=__version__,
        input_features=list(record.input_features),
        output_features=list(record.output_features),
        input_names=_names(record.input_names, "input_names", n_inputs, "x"),
        output_names=_names(record.output_names, "output_names", n_outputs, "y"),
        fps=fps,
        input_lower=inputs[0],
        input_upper=inputs[1],
        workspace_lower=workspace[0],
        workspace_upper=workspace[1],
        bounds_source=source,
        source_json=source_json,
    )
