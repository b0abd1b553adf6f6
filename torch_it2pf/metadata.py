"""What a fitted model records about its data: one typed, versioned record, one reader, one writer.

``model.metadata`` (saved in the checkpoint's JSON and carried into exported modules) is the dict
:func:`write_metadata` makes from a :class:`ModelMetadata`; :func:`read_metadata` turns any
recorded dict back into one, checking every field's type, so a writer and a reader can never
disagree on a key again. Older records are read: version 0 (before this module) used the same
keys, except that the assistance experiment wrote the output range as
``workspace {"low", "high"}``, which is read as ``workspace_bounds``. A record of a newer version
is refused with a message.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["METADATA_VERSION", "Bounds", "ModelMetadata", "read_metadata", "write_metadata"]

METADATA_VERSION = 1


@dataclass(frozen=True)
class Bounds:
    """Per-column range: ``lower[i] <= upper[i]``, no NaN (infinite where unknown)."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.lower) != len(self.upper):
            raise ValueError(
                f"bounds have {len(self.lower)} lower and {len(self.upper)} upper values"
            )
        if any(math.isnan(v) for v in (*self.lower, *self.upper)) or any(
            lo > hi for lo, hi in zip(self.lower, self.upper, strict=True)
        ):
            raise ValueError(f"bounds need lower <= upper without NaN, got {self}")

    @classmethod
    def of_columns(cls, values: object) -> Bounds:
        """The per-column minimum and maximum of ``values``, an ``(N, k)`` array, ``N >= 1``."""
        array = np.asarray(values, dtype=np.float64)
        if array.ndim != 2 or array.shape[0] == 0:
            raise ValueError(f"bounds need an (N, k) array with N >= 1, got shape {array.shape}")
        return cls(tuple(array.min(0).tolist()), tuple(array.max(0).tolist()))

    def to_dict(self) -> dict:
        return {"lower": list(self.lower), "upper": list(self.upper)}


@dataclass(frozen=True)
class ModelMetadata:
    """Facts about the data a model was fitted on (every field optional, typed).

    Attributes:
        model_name: registry name of the model.
        input_features, output_features: LeRobot feature keys read and predicted.
        input_spec, output_spec: canonical selections (``observation.leader_ee[x,y,z]``).
        input_names, output_names: one element name per input / output column.
        fps, dt: the data's frame rate and the fitted sample time (s).
        dataset: ``{"root", "repo_id"}`` of the LeRobot dataset.
        derived: forward-kinematics features by name (``data/derived.py``).
        context: per-episode context features by name (``data/context.py``).
        frames: task frames by name (``data/context.py``).
        clocks: phase clocks by name (``data/clock.py``).
        split: the split's segments (``DatasetSplit.to_dict``).
        train_episodes, val_episodes, test_episodes: episode indices of each part.
        input_bounds, workspace_bounds: training range of the inputs and of the outputs.
        selection: the candidates scored by ``it2pf-train --select`` and the one chosen.
        tuned: what ``it2pf-tune`` did.
        version: the record's format version.
    """

    model_name: str = ""
    input_features: tuple[str, ...] = ()
    output_features: tuple[str, ...] = ()
    input_spec: tuple[str, ...] = ()
    output_spec: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    fps: float | None = None
    dt: float | None = None
    dataset: dict | None = None
    derived: dict = field(default_factory=dict)
    context: dict = field(default_factory=dict)
    frames: dict = field(default_factory=dict)
    clocks: dict = field(default_factory=dict)
    split: dict | None = None
    train_episodes: tuple[int, ...] = ()
    val_episodes: tuple[int, ...] = ()
    test_episodes: tuple[int, ...] = ()
    input_bounds: Bounds | None = None
    workspace_bounds: Bounds | None = None
    selection: dict | None = None
    tuned: dict | None = None
    version: int = METADATA_VERSION


_STRINGS = (
    "input_features",
    "output_features",
    "input_spec",
    "output_spec",
    "input_names",
    "output_names",
)
_EPISODES = ("train_episodes", "val_episodes", "test_episodes")
_DICTS = ("dataset", "derived", "context", "frames", "clocks", "split", "selection", "tuned")


def _strings(value: object, key: str) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list | tuple) or not all(isinstance(v, str) for v in items):
        raise ValueError(f"metadata[{key!r}] must be a string or a list of strings, got {value!r}")
    return tuple(items)


def _bounds(value: object, key: str) -> Bounds:
    if isinstance(value, dict):
        pair = next(
            (
                (value[a], value[b])
                for a, b in (("lower", "upper"), ("min", "max"), ("low", "high"))
                if a in value and b in value
            ),
            None,
        )
    else:
        pair = tuple(value) if isinstance(value, list | tuple) and len(value) == 2 else None
    if pair is None or not all(isinstance(side, list | tuple) for side in pair):
        raise ValueError(
            f"metadata[{key!r}] must be {{'lower': [...], 'upper': [...]}}, got {value!r}"
        )
    try:
        lower, upper = (tuple(float(v) for v in side) for side in pair)
    except (TypeError, ValueError) as err:
        raise ValueError(f"metadata[{key!r}] must hold numbers, got {value!r}") from err
    try:
        return Bounds(lower, upper)
    except ValueError as err:
        raise ValueError(f"metadata[{key!r}]: {err}") from err


def _number(value: object, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ValueError(f"metadata[{key!r}] must be a positive number, got {value!r}")
    return float(value)


def read_metadata(data: dict) -> ModelMetadata:
    """A recorded metadata dict as a :class:`ModelMetadata`.

    Raises:
        ValueError: on a field of the wrong type, unknown keys, or a newer version.
    """
    if not isinstance(data, dict):
        raise ValueError(f"metadata must be a dict, got {type(data).__name__}")
    data = dict(data)
    version = data.pop("version", 0)
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise ValueError(f"metadata version must be an int >= 0, got {version!r}")
    if version > METADATA_VERSION:
        raise ValueError(
            f"metadata of version {version}; this torch-it2pf reads versions up to "
            f"{METADATA_VERSION}: upgrade torch-it2pf"
        )
    if "workspace" in data and "workspace_bounds" not in data:  # version 0, assistance runs
        data["workspace_bounds"] = data.pop("workspace")
    known = {f.name for f in dataclasses.fields(ModelMetadata)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown metadata keys {unknown}; known: {sorted(known - {'version'})}")
    fields: dict[str, object] = {}
    for key, value in data.items():
        if value is None:
            continue
        if key in _STRINGS:
            fields[key] = _strings(value, key)
        elif key in _EPISODES:
            if not isinstance(value, list | tuple) or not all(
                isinstance(v, int) and not isinstance(v, bool) for v in value
            ):
                raise ValueError(f"metadata[{key!r}] must be a list of ints, got {value!r}")
            fields[key] = tuple(value)
        elif key in _DICTS:
            if not isinstance(value, dict):
                raise ValueError(f"metadata[{key!r}] must be a dict, got {value!r}")
            fields[key] = value
        elif key in ("input_bounds", "workspace_bounds"):
            fields[key] = _bounds(value, key)
        elif key in ("fps", "dt"):
            fields[key] = _number(value, key)
        elif not isinstance(value, str):
            raise ValueError(f"metadata[{key!r}] must be a string, got {value!r}")
        else:
            fields[key] = value
    return ModelMetadata(**fields, version=METADATA_VERSION)


def write_metadata(meta: ModelMetadata) -> dict:
    """The JSON dict of ``meta`` (what ``model.metadata`` holds); inverse of
    :func:`read_metadata`."""
    out: dict[str, object] = {}
    for f in dataclasses.fields(meta):
        value = getattr(meta, f.name)
        if isinstance(value, Bounds):
            value = value.to_dict()
        elif isinstance(value, tuple):
            value = list(value)
        if value is not None and value != [] and value != {}:
            out[f.name] = value
    return out
