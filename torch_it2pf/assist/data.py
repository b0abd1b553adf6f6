"""Per-episode columns of a recorded LeRobot dataset, for fitting and calibrating assistance models.

A thin layer over the trainer's readers: :class:`~torch_it2pf.data.source.LeRobotSource` opens the
dataset and reads whole columns, :func:`~torch_it2pf.data.selection.resolve_selection` resolves a
selection spec such as ``action[leader_x,leader_y,leader_z]``; the rows are then cut at the
episode boundaries (``ds.meta.episodes``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from torch_it2pf.data.selection import resolve_selection, select_columns
from torch_it2pf.data.source import LeRobotSource

__all__ = ["input_spec", "load_columns", "training_inputs"]


def load_columns(
    root: str | Path,
    spec: str | Sequence[str],
    episodes: Sequence[int] | None = None,
    repo_id: str | None = None,
) -> list[np.ndarray]:
    """The selected columns, one ``(T_i, k)`` float64 array per episode.

    Args:
        root: dataset directory.
        spec: selection spec(s), e.g. ``"action[leader_x,leader_y,leader_z]"``.
        episodes: episode indices to return, in this order (default: all).
        repo_id: LeRobot repo id (a label offline).

    Raises:
        ValueError: on a missing dataset, an unknown feature or element, or a missing episode.
    """
    source = LeRobotSource(root, repo_id)
    selections = resolve_selection(spec, source.features)
    values = select_columns(source.read([s.key for s in selections]), selections)
    segments = {seg.episode: seg for seg in source.episodes}
    wanted = sorted(segments) if episodes is None else [int(e) for e in episodes]
    missing = [e for e in wanted if e not in segments]
    if missing:
        raise ValueError(f"{root} has episodes {sorted(segments)}; asked for {missing}")
    return [values[segments[e].start : segments[e].stop] for e in wanted]


def input_spec(metadata: dict) -> list[str]:
    """The input selection of a checkpoint: ``input_spec`` if recorded (``it2pf-train``), else
    ``key[names]`` from ``input_features`` (one key) and ``input_names``."""
    if metadata.get("input_spec"):
        spec = metadata["input_spec"]
        return [spec] if isinstance(spec, str) else list(spec)
    keys, names = metadata.get("input_features"), metadata.get("input_names")
    keys = [keys] if isinstance(keys, str) else list(keys or [])
    if len(keys) != 1 or not names:
        raise ValueError(
            f"model metadata gives no input selection (input_spec, or one of "
            f"input_features with input_names); got features {keys}"
        )
    return [f"{keys[0]}[{','.join(str(n).removeprefix(keys[0] + '.') for n in names)}]"]


def training_inputs(metadata: dict) -> list[np.ndarray]:
    """The training episodes' model inputs of a checkpoint, from the dataset in its metadata.

    Needs ``dataset.root``, ``train_episodes`` and the input selection (:func:`input_spec`).
    A checkpoint with ``context``, ``frames`` or ``clocks`` gets its inputs as the trainer made
    them (:func:`torch_it2pf.training.prepared.prepare_data`): context held, framed columns
    shifted, clocks run.

    Raises:
        ValueError: naming what is missing.
    """
    dataset = metadata.get("dataset") or {}
    if not dataset.get("root") or not metadata.get("train_episodes"):
        raise ValueError(
            "model metadata lacks dataset.root or train_episodes: cannot find the "
            "training inputs to calibrate the safety layer (train with "
            "it2pf-train, or run without safety)"
        )
    if metadata.get("context") or metadata.get("frames") or metadata.get("clocks"):
        from torch_it2pf.training.config import DataConfig, SplitConfig
        from torch_it2pf.training.prepared import config_from_metadata, prepare_data

        episodes = [int(e) for e in metadata["train_episodes"]]
        config, _ = config_from_metadata(
            metadata,
            DataConfig(split=SplitConfig(test=0.0, train_episodes=episodes, test_episodes=[])),
        )
        data = prepare_data(config)
        part = data.part("train")
        return [part.x[p] for p in part.pieces()]
    return load_columns(
        dataset["root"],
        input_spec(metadata),
        [int(e) for e in metadata["train_episodes"]],
        dataset.get("repo_id"),
    )
