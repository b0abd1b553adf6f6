"""Per-episode columns of a recorded LeRobot dataset, for fitting and calibrating assistance models.

Reads whole columns through ``LeRobotDataset(repo_id, root=...).hf_dataset`` and cuts them at the
episode boundaries of ``ds.meta.episodes`` (``dataset_from_index``, ``dataset_to_index``). Element
names are those of the feature's ``names`` in ``meta/info.json`` (:mod:`torch_it2pf.data.
recording`), e.g. ``action`` / ``leader_x`` or ``observation.leader_ee`` / ``x``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["load_columns", "training_inputs"]


def _open(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if not (root / "meta" / "info.json").is_file():
        raise ValueError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    return LeRobotDataset(f"local/{root.name}", root=root)


def load_columns(root: str | Path, key: str, names: Sequence[str],
                 episodes: Sequence[int] | None = None) -> list[np.ndarray]:
    """Elements ``names`` of feature ``key``, one ``(T_i, len(names))`` float64 array per episode.

    Args:
        root: dataset directory.
        key: feature key, e.g. ``"action"``.
        names: element names of that feature, in the wanted order.
        episodes: episode indices to return (default: all, in order).

    Raises:
        ValueError: on a missing dataset, feature, element or episode.
    """
    ds = _open(Path(root))
    features = ds.meta.features
    if key not in features:
        raise ValueError(f"{root} has no feature {key!r}; it has {sorted(features)}")
    available = list(features[key].get("names") or [])
    missing = [n for n in names if n not in available]
    if missing:
        raise ValueError(f"feature {key!r} of {root} has no elements {missing}; it has "
                         f"{available}")
    meta = ds.meta.episodes
    starts, stops = meta["dataset_from_index"], meta["dataset_to_index"]
    wanted = range(len(starts)) if episodes is None else episodes
    bad = [e for e in wanted if not 0 <= e < len(starts)]
    if bad:
        raise ValueError(f"{root} has episodes 0..{len(starts) - 1}; asked for {bad}")
    column = np.asarray(ds.hf_dataset.with_format("numpy")[key], dtype=np.float64)
    cols = [available.index(n) for n in names]
    return [column[int(starts[e]):int(stops[e])][:, cols] for e in wanted]


def training_inputs(metadata: dict) -> list[np.ndarray]:
    """The training episodes' model inputs recorded in a checkpoint's metadata.

    Needs ``dataset.root``, ``input_features`` (one key), ``input_names`` and ``train_episodes``.

    Raises:
        ValueError: naming the missing entry.
    """
    missing = [k for k in ("dataset", "input_features", "input_names", "train_episodes")
               if not metadata.get(k)]
    if missing or not metadata["dataset"].get("root"):
        raise ValueError(f"model metadata lacks {missing or ['dataset.root']}: cannot find the "
                         "training inputs to calibrate the safety layer (pass the dataset, or "
                         "run without safety)")
    keys = metadata["input_features"]
    keys = [keys] if isinstance(keys, str) else list(keys)
    if len(keys) != 1:
        raise ValueError(f"calibration needs inputs from one feature, got {keys}")
    names = [str(n).removeprefix(f"{keys[0]}.") for n in metadata["input_names"]]
    return load_columns(metadata["dataset"]["root"], keys[0], names,
                        [int(e) for e in metadata["train_episodes"]])
