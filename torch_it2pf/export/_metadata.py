"""What an exported predictor records about its model and data, gathered from a fitted model.

The trainer stores facts about the data in ``model.metadata`` (a JSON dict saved with the
checkpoint). The export reads these keys, all optional:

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


def _feature_list(value: object, key: str) -> list[str]:
    if value is None:
        return []
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list | tuple) or not all(isinstance(v, str) for v in items):
        raise ValueError(f"metadata[{key!r}] must be a string or a list of strings, got {value!r}")
    return list(items)


def _names(value: object, key: str, width: int, prefix: str) -> list[str]:
    if value is None:
        return [f"{prefix}{i}" for i in range(width)]
    names = _feature_list(value, key)
    if len(names) != width:
        raise ValueError(f"metadata[{key!r}] has {len(names)} names but the model has {width} "
                         f"columns: {names}")
    return names


def _bounds(value: object, key: str, width: int) -> tuple[list[float], list[float]] | None:
    """Parses one bounds entry into ``(lower, upper)`` lists of ``width`` floats."""
    if value is None:
        return None
    if isinstance(value, dict):
        pair = next(((value[a], value[b]) for a, b in (("lower", "upper"), ("min", "max"))
                     if a in value and b in value), None)
    else:
        pair = tuple(value) if isinstance(value, list | tuple) and len(value) == 2 else None
    if pair is None or not all(isinstance(side, list | tuple) for side in pair):
        raise ValueError(f"metadata[{key!r}] must be {{'lower': [...], 'upper': [...]}}, "
                         f"{{'min': [...], 'max': [...]}} or [lower, upper], got {value!r}")
    try:
        lower, upper = ([float(v) for v in side] for side in pair)
    except (TypeError, ValueError) as err:
        raise ValueError(f"metadata[{key!r}] must hold numbers, got {value!r}") from err
    if len(lower) != width or len(upper) != width:
        raise ValueError(f"metadata[{key!r}] must give {width} lower and upper bounds, got "
                         f"{len(lower)} and {len(upper)}")
    if any(math.isnan(v) for v in lower + upper) or any(
            lo > hi for lo, hi in zip(lower, upper, strict=True)):
        raise ValueError(f"metadata[{key!r}] needs lower <= upper without NaN, got {value!r}")
    return lower, upper


def collect_metadata(model_name: str, config: dict, metadata: dict, n_inputs: int,
                     n_outputs: int, dt: float,
                     target_range: tuple[list[float], list[float]] | None = None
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
    if metadata.get("fps") is not None and not math.isclose(float(metadata["fps"]), fps,
                                                            rel_tol=1e-6):
        raise ValueError(f"metadata['fps'] = {metadata['fps']} disagrees with the model's fitted "
                         f"dt = {dt} s (fps {fps:.6g})")
    inputs = _bounds(metadata.get("input_bounds"), "input_bounds", n_inputs)
    workspace = _bounds(metadata.get("workspace_bounds"), "workspace_bounds", n_outputs)
    source = "metadata"
    if workspace is None:
        workspace = target_range
        source = "training targets" if target_range is not None else "unknown"
    unknown_in, unknown_out = ([-_INF] * n_inputs, [_INF] * n_inputs), (
        [-_INF] * n_outputs, [_INF] * n_outputs)
    inputs = inputs or unknown_in
    workspace = workspace or unknown_out
    source_json = json.dumps({"model_name": model_name, "config": config,
                              "metadata": metadata}, sort_keys=True)
    return ExportMetadata(
        model_name=model_name, package_version=__version__,
        input_features=_feature_list(metadata.get("input_features"), "input_features"),
        output_features=_feature_list(metadata.get("output_features"), "output_features"),
        input_names=_names(metadata.get("input_names"), "input_names", n_inputs, "x"),
        output_names=_names(metadata.get("output_names"), "output_names", n_outputs, "y"),
        fps=fps, input_lower=inputs[0], input_upper=inputs[1], workspace_lower=workspace[0],
        workspace_upper=workspace[1], bounds_source=source, source_json=source_json)
