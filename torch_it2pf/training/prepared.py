"""Learning arrays from a LeRobot dataset: selected inputs and outputs, split into parts.

:func:`prepare_data` opens the dataset (:class:`~torch_it2pf.data.source.LeRobotSource`), adds the
derived forward-kinematics features, resolves the ``input`` / ``output`` selections, reads the
needed columns once and splits the episodes; :class:`PreparedData` then hands out each part as
arrays and writes the ``metadata`` a checkpoint carries (feature names, fps, dataset, split,
workspace bounds), which :func:`config_from_metadata` reads back for evaluation and tuning.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torch_it2pf._validation import constant_columns
from torch_it2pf.data.clock import PhaseClock
from torch_it2pf.data.context import ContextFeature, TaskFrame
from torch_it2pf.data.derived import ForwardKinematicsFeature
from torch_it2pf.data.selection import (
    ColumnSelection,
    column_labels,
    resolve_selection,
    select_columns,
)
from torch_it2pf.data.source import LeRobotSource
from torch_it2pf.data.splits import DatasetSplit, Segment, split_dataset
from torch_it2pf.metadata import Bounds, ModelMetadata, write_metadata
from torch_it2pf.training.config import (
    ClockConfig,
    ContextConfig,
    DataConfig,
    DatasetConfig,
    ForwardKinematicsConfig,
    FrameConfig,
    SplitConfig,
    require_data,
)

__all__ = ["Part", "PreparedData", "config_from_metadata", "prepare_data"]


@dataclass(frozen=True)
class Part:
    """One split part: ``x (N, n)``, ``y (N, p)`` float64, ``episode_index (N,)`` int64."""

    x: np.ndarray
    y: np.ndarray
    episode_index: np.ndarray
    segments: tuple[Segment, ...]

    def __len__(self) -> int:
        return self.x.shape[0]

    def pieces(self) -> list[slice]:
        """Row slices of the part's segments (one per episode, or per time segment)."""
        bounds = np.cumsum([0, *(len(s) for s in self.segments)])
        return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


@dataclass
class PreparedData:
    """A dataset's selected columns and its split (see the module docstring).

    Attributes:
        source: the opened dataset.
        inputs, outputs: the resolved selections (``n`` and ``p`` columns in all).
        derived: the derived features by name.
        split: the segments of each part.
        x_all: ``(n_frames, n)`` float64 inputs of every dataset row (in the frame, if any).
        y_all: ``(n_frames, p)`` float64 outputs of every dataset row (in the frame, if any).
        context: the context features by name (``context.NAME``).
        frames: the task frames by name (each column shifted by at most one).
        clocks: the phase clocks by name (``clock.NAME``).
    """

    source: LeRobotSource
    inputs: list[ColumnSelection]
    outputs: list[ColumnSelection]
    derived: dict[str, ForwardKinematicsFeature]
    split: DatasetSplit
    x_all: np.ndarray
    y_all: np.ndarray
    context: dict[str, ContextFeature] = dataclasses.field(default_factory=dict)
    frames: dict[str, TaskFrame] = dataclasses.field(default_factory=dict)
    clocks: dict[str, PhaseClock] = dataclasses.field(default_factory=dict)

    @property
    def fps(self) -> float:
        return self.source.fps

    @property
    def dt(self) -> float:
        return 1.0 / self.source.fps

    @property
    def input_names(self) -> list[str]:
        return column_labels(self.inputs)

    @property
    def output_names(self) -> list[str]:
        return column_labels(self.outputs)

    def part(self, name: str) -> Part:
        """The arrays of part ``name`` (``train``, ``val`` or ``test``); may be empty."""
        segments = self.split.part(name)
        rows = (
            np.concatenate([np.arange(s.start, s.stop) for s in segments])
            if segments
            else np.zeros(0, dtype=np.int64)
        )
        ids = (
            np.concatenate([np.full(len(s), s.episode) for s in segments])
            if segments
            else np.zeros(0, dtype=np.int64)
        )
        return Part(self.x_all[rows], self.y_all[rows], ids.astype(np.int64), segments)

    def constant_inputs(self, name: str = "train") -> list[str]:
        """Names of the input columns constant over part ``name`` (a context shared by its
        episodes): a model cannot be fitted on them."""
        return [self.input_names[i] for i in constant_columns(self.part(name).x)]

    def with_split(self, split: DatasetSplit) -> PreparedData:
        """The same columns with another split (e.g. validation carved from training)."""
        return dataclasses.replace(self, split=split)

    def metadata(self, model_name: str) -> dict:
        """The JSON ``model.metadata`` a checkpoint carries (a written :class:`ModelMetadata`)."""
        return write_metadata(
            ModelMetadata(
                model_name=model_name,
                input_features=tuple(dict.fromkeys(s.key for s in self.inputs)),
                output_features=tuple(dict.fromkeys(s.key for s in self.outputs)),
                input_spec=tuple(s.spec for s in self.inputs),
                output_spec=tuple(s.spec for s in self.outputs),
                input_names=tuple(self.input_names),
                output_names=tuple(self.output_names),
                fps=self.fps,
                dt=self.dt,
                dataset={"root": str(self.source.root), "repo_id": self.source.repo_id},
                derived={k: v.to_dict() for k, v in self.derived.items()},
                context={k: v.to_dict() for k, v in self.context.items()},
                frames={k: v.to_dict() for k, v in self.frames.items()},
                clocks={k: v.to_dict() for k, v in self.clocks.items()},
                split=self.split.to_dict(),
                train_episodes=tuple(self.split.episodes("train")),
                val_episodes=tuple(self.split.episodes("val")),
                test_episodes=tuple(self.split.episodes("test")),
                input_bounds=Bounds.of_columns(self.part("train").x),
                workspace_bounds=Bounds.of_columns(self.part("train").y),
            )
        )


def prepare_data(config: DataConfig, split: DatasetSplit | None = None) -> PreparedData:
    """Opens, selects, derives and splits as ``config`` says (or with the given ``split``).

    Raises:
        ValueError: naming the problem (path, feature, slice, derived model, split, overlap, a
            NaN or inf in any part's rows).
    """
    require_data(config)
    source = LeRobotSource(config.dataset.root, config.dataset.repo_id)
    features = dict(source.features)
    derived = {}
    for name, fk in config.derived.items():
        derived[name] = ForwardKinematicsFeature(
            name, fk.model, fk.joints, fk.end_link, source.features
        )
        features[name] = derived[name].spec()
    context = {
        name: ContextFeature(name, c.source, c.at, source.features, c.rest_window, c.rest_tolerance)
        for name, c in config.context.items()
    }
    features.update({c.key: c.spec() for c in context.values()})
    clocks = {
        name: PhaseClock(name, c.kind, source.features, c.source, c.radius, c.cap, c.anchor)
        for name, c in config.clocks.items()
    }
    features.update({c.key: c.spec() for c in clocks.values()})
    inputs = resolve_selection(config.input, features)
    outputs = resolve_selection(config.output, features)
    shared = {(s.key, i) for s in inputs for i in s.indices} & {
        (s.key, i) for s in outputs for i in s.indices
    }
    if shared:
        raise ValueError(
            f"input and output share element(s) {sorted(shared)}: the model would "
            "learn the identity; select disjoint columns"
        )
    frames = {
        name: TaskFrame(f.origin, f.input, f.output, features, inputs, outputs, f.smoothing_s)
        for name, f in config.frames.items()
    }
    for role in ("input", "output"):
        shifted = [c for f in frames.values() for c in getattr(f, f"{role}_columns")]
        if len(shifted) != len(set(shifted)):
            raise ValueError(
                f"two frames shift the same {role} column; each column may be in one frame only"
            )
    origins = [s for f in frames.values() for s in f.origin]
    computed = set(derived) | {c.key for c in context.values()} | {c.key for c in clocks.values()}
    keys = {s.key for s in inputs + outputs + origins if s.key not in computed}
    keys |= {k for name, d in derived.items() for k in d.keys}
    keys |= {c.selection.key for c in context.values()}
    keys |= {c.selection.key for c in clocks.values() if c.selection is not None}
    columns = source.read(sorted(keys))
    for name, feature in derived.items():
        columns[name] = feature.compute(columns)
    for held in context.values():
        columns[held.key] = held.compute(columns, source.episodes)
    for clock in clocks.values():
        columns[clock.key] = clock.compute(columns, source.episodes, 1.0 / source.fps)
    if split is None:
        s = config.split or SplitConfig()
        split = split_dataset(
            source.episodes,
            source.fps,
            test=s.test,
            val=s.val,
            seed=s.seed,
            train_episodes=s.train_episodes,
            val_episodes=s.val_episodes,
            test_episodes=s.test_episodes,
            gap_s=s.gap_s,
        )
    x_all, y_all = select_columns(columns, inputs), select_columns(columns, outputs)
    for frame in frames.values():  # origins are read from the unshifted columns
        origin = frame.origin_values(columns, source.episodes, 1.0 / source.fps)
        x_all, y_all = frame.apply(x_all, y_all, origin)
    for what, values, selections in (("input", x_all, inputs), ("output", y_all, outputs)):
        _check_finite(values, what, column_labels(selections), split, source)
    return PreparedData(
        source, inputs, outputs, derived, split, x_all, y_all, context, frames, clocks
    )


def _check_finite(
    values: np.ndarray, what: str, labels: list[str], split: DatasetSplit, source: LeRobotSource
) -> None:
    """Requires the rows of every split part to be finite; names the first bad frame if not."""
    for part in ("train", "val", "test"):
        for segment in split.part(part):
            bad = ~np.isfinite(values[segment.start : segment.stop])
            if bad.any():
                row, column = np.argwhere(bad)[0]
                start = next(e.start for e in source.episodes if e.episode == segment.episode)
                frame = segment.start + int(row) - start
                raise ValueError(
                    f"{what} column {labels[column]} is "
                    f"{values[segment.start + row, column]} at frame {frame} of "
                    f"episode {segment.episode} (the {part} part) in "
                    f"{source.root}; drop that episode from the split or repair "
                    f"the data"
                )


def config_from_metadata(
    metadata: dict, config: DataConfig
) -> tuple[DataConfig, DatasetSplit | None]:
    """The data config of a checkpoint: fields left empty in ``config`` come from the
    checkpoint's recorded ``metadata``; so does the split, unless ``config.split`` is set or the
    dataset differs from the recorded one.

    Returns:
        ``(config, split)``, ``split`` None when it is to be computed from ``config.split``.
    """
    recorded = metadata.get("dataset", {})
    if not recorded and not config.dataset.root:
        raise ValueError(
            "the checkpoint records no dataset (it was not written by it2pf-train);"
            " pass --dataset.root, --input and --output"
        )
    dataset = (
        config.dataset
        if config.dataset.root
        else DatasetConfig(recorded.get("root", ""), recorded.get("repo_id"))
    )
    derived = config.derived or {
        k: ForwardKinematicsConfig(**v) for k, v in metadata.get("derived", {}).items()
    }
    context = config.context or {
        k: ContextConfig(
            v["source"],
            **{f: v[f] for f in ("at", "rest_window", "rest_tolerance") if f in v},
        )
        for k, v in metadata.get("context", {}).items()
    }
    frames = config.frames or {
        k: FrameConfig(v["origin_spec"], v["input"], v["output"], v.get("smoothing_s", 0.0))
        for k, v in metadata.get("frames", {}).items()
    }
    clocks = config.clocks or {
        k: ClockConfig(**PhaseClock.record_arguments(v))
        for k, v in metadata.get("clocks", {}).items()
    }
    merged = DataConfig(
        dataset=dataset,
        input=config.input or metadata.get("input_spec", []),
        output=config.output or metadata.get("output_spec", []),
        derived=derived,
        split=config.split or SplitConfig(),
        context=context,
        frames=frames,
        clocks=clocks,
    )
    same = bool(recorded) and str(Path(dataset.root).expanduser().resolve()) == recorded.get("root")
    if config.split is None and not same:
        raise ValueError(
            f"the checkpoint's recorded split belongs to {recorded.get('root')}; "
            f"for {dataset.root} give a split, e.g. --split.test 0.2"
        )
    split = DatasetSplit.from_dict(metadata["split"]) if config.split is None else None
    return merged, split
