"""Any LeRobot v3 dataset on disk, opened offline, read by whole columns.

:class:`LeRobotSource` checks the directory before LeRobot sees it (LeRobot creates a missing root
and then tries to download the dataset from the Hub), opens it with
``LeRobotDataset(repo_id, root=...)``, lists its numeric vector features (what
:mod:`torch_it2pf.data.selection` can select) and its episodes (``ds.meta.episodes``:
``dataset_from_index``, ``dataset_to_index``), and reads whole columns through ``ds.hf_dataset``,
which is far faster than indexing frames one by one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from torch_it2pf.data.splits import Segment

__all__ = ["LeRobotSource", "NUMERIC_DTYPES"]

NUMERIC_DTYPES = (
    "float16",
    "float32",
    "float64",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "bool",
)
_INDEX_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def _check_root(root: Path) -> dict:
    """The parsed ``meta/info.json`` of a finalised v3 dataset at ``root``, else ValueError."""
    if not root.exists():
        raise ValueError(
            f"dataset path {root} does not exist; pass --dataset.root with the "
            "directory of a LeRobot dataset (it holds meta/info.json)"
        )
    info_path = root / "meta" / "info.json"
    if not root.is_dir() or not info_path.is_file():
        raise ValueError(
            f"{root} is not a LeRobot dataset: {info_path} is missing; pass "
            "--dataset.root with the directory that holds meta/ and data/"
        )
    try:
        info = json.loads(info_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
        raise ValueError(
            f"{root} is not a LeRobot dataset: {info_path} is not JSON ({err})"
        ) from err
    if not isinstance(info, dict):
        raise ValueError(
            f"{root} is not a LeRobot dataset: {info_path} holds a "
            f"{type(info).__name__}, not an object"
        )
    version = str(info.get("codebase_version", "unknown"))
    if not version.startswith("v3"):
        raise ValueError(
            f"{root} is a LeRobot dataset of format {version}; this reader needs "
            "v3.x: convert it with lerobot's v2.1-to-v3.0 conversion script"
        )
    if not any((root / "meta" / "episodes").glob("**/*.parquet")):
        raise ValueError(
            f"{root} has no episode metadata (meta/episodes/*.parquet): the dataset "
            "was not finalised; call LeRobotDataset.finalize() after recording"
        )
    if not any((root / "data").glob("**/*.parquet")):
        raise ValueError(f"{root} has no data files (data/**/*.parquet)")
    fps = info.get("fps")
    if (
        isinstance(fps, bool)
        or not isinstance(fps, int | float)
        or not math.isfinite(fps)
        or fps <= 0
    ):
        raise ValueError(f"{info_path}: fps must be a positive number, got {fps!r}")
    return info


class LeRobotSource:
    """A LeRobot v3.0 dataset on disk.

    Args:
        root: dataset directory (holds ``meta/info.json``).
        repo_id: LeRobot repo id; only a label offline (default ``local/<root name>``).

    Attributes:
        root: the resolved directory.
        repo_id: the repo id used.
        fps: frames per second.
        features: the numeric 1-D features ``{key: {"dtype", "shape", "names"}}``, without the
            bookkeeping columns (``timestamp``, ``frame_index``, ``episode_index``, ...).
        episodes: one :class:`~torch_it2pf.data.splits.Segment` (rows ``[start, stop)``) per
            episode.

    Raises:
        ValueError: if the path does not exist, is not a (finalised, v3) LeRobot dataset,
            LeRobot cannot open it, or its ``fps`` disagrees with its timestamps.
    """

    def __init__(self, root: str | Path, repo_id: str | None = None) -> None:
        self.root = Path(root).expanduser().resolve()
        _check_root(self.root)
        self.repo_id = repo_id or f"local/{self.root.name}"
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        try:
            self.dataset = LeRobotDataset(self.repo_id, root=self.root, video_backend="pyav")
        except Exception as err:  # LeRobot raises many types; report them as one
            raise ValueError(
                f"LeRobot cannot open the dataset at {self.root}: {type(err).__name__}: {err}"
            ) from err
        meta = self.dataset.meta
        self.fps = float(meta.fps)
        self.features = {
            key: {"dtype": ft["dtype"], "shape": tuple(ft["shape"]), "names": ft.get("names")}
            for key, ft in meta.features.items()
            if key not in _INDEX_KEYS and ft["dtype"] in NUMERIC_DTYPES and len(ft["shape"]) <= 1
        }
        episodes = meta.episodes.select_columns(
            ["episode_index", "dataset_from_index", "dataset_to_index"]
        ).with_format("numpy")[:]
        self.episodes = [
            Segment(int(e), int(a), int(b))
            for e, a, b in zip(
                episodes["episode_index"],
                episodes["dataset_from_index"],
                episodes["dataset_to_index"],
                strict=True,
            )
        ]
        self.n_frames = len(self.dataset.hf_dataset)
        self._check_fps()

    def _check_fps(self) -> None:
        """Requires ``fps`` in info.json to match the timestamps (the model's dt is ``1 / fps``).

        The median frame step within episodes must be ``1 / fps`` to 1%.
        """
        if "timestamp" not in self.dataset.meta.features or self.n_frames < 2:
            return
        table = self.dataset.hf_dataset.select_columns(["timestamp", "episode_index", "index"])
        table = table.with_format("numpy")[:]
        order = np.argsort(np.asarray(table["index"]), kind="stable")
        time = np.asarray(table["timestamp"], dtype=np.float64).reshape(-1)[order]
        episode = np.asarray(table["episode_index"]).reshape(-1)[order]
        steps = np.diff(time)[episode[1:] == episode[:-1]]
        if steps.size == 0:
            return
        step = float(np.median(steps))
        if not step > 0 or abs(step * self.fps - 1.0) > 0.01:
            measured = f"{1.0 / step:.6g} fps" if step > 0 else "they do not advance"
            raise ValueError(
                f"{self.root / 'meta' / 'info.json'} says fps = {self.fps:g}, but "
                f"the timestamps advance by {step:.6g} s per frame ({measured}); "
                f"correct fps there (the model's sample time is 1 / fps)"
            )

    def read(self, keys: Sequence[str]) -> dict[str, np.ndarray]:
        """Whole columns ``{key: (n_frames, size)}`` float64, row ``i`` = dataset index ``i``."""
        unknown = [k for k in keys if k not in self.features]
        if unknown:
            raise ValueError(
                f"cannot read {unknown}: not numeric vector features of "
                f"{self.root}; available: {sorted(self.features)}"
            )
        table = self.dataset.hf_dataset.select_columns([*dict.fromkeys(keys), "index"])
        table = table.with_format("numpy")[:]
        order = np.argsort(np.asarray(table["index"]), kind="stable")
        return {
            k: np.asarray(table[k], dtype=np.float64).reshape(self.n_frames, -1)[order]
            for k in dict.fromkeys(keys)
        }

    def describe(self) -> str:
        """One line: repo id, path (relative to the working directory when inside it), fps,
        episode and frame counts."""
        try:
            where = self.root.relative_to(Path.cwd())
        except ValueError:
            where = self.root
        return (
            f"{self.repo_id} at {where}: {len(self.episodes)} episodes, "
            f"{self.n_frames} frames, {self.fps:g} fps"
        )
