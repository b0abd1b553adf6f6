"""Train / validation / test splits of a dataset by episode, or in time for a single episode.

Split by episode where the data has episodes (docs/design.md, section 2: a split inside one
trajectory flatters every method). Episodes go to the parts by explicit lists or by seeded
fractions. A dataset of one episode is split in time instead, ``train | gap | val | gap |
test`` with gaps of ``gap_s`` seconds, so that the test samples are not the immediate
neighbours of training samples; :attr:`DatasetSplit.in_time` records that and
:meth:`DatasetSplit.describe` says so.

Every part is a tuple of :class:`Segment`, a contiguous block ``[start, stop)`` of dataset rows of
one episode, so episode splits and time splits are handled alike downstream.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["PARTS", "DatasetSplit", "Segment", "split_dataset", "validation_folds"]

PARTS = ("train", "val", "test")


@dataclass(frozen=True)
class Segment:
    """Rows ``[start, stop)`` of the dataset, all from episode ``episode``."""

    episode: int
    start: int
    stop: int

    def __len__(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class DatasetSplit:
    """The segments of each part; ``in_time`` is True for a split inside one episode."""

    train: tuple[Segment, ...]
    val: tuple[Segment, ...] = ()
    test: tuple[Segment, ...] = ()
    in_time: bool = False
    gap_frames: int = 0

    def part(self, name: str) -> tuple[Segment, ...]:
        if name not in PARTS:
            raise ValueError(f"unknown split part {name!r}; valid: {', '.join(PARTS)}")
        return getattr(self, name)

    def episodes(self, name: str) -> list[int]:
        """Episode indices of part ``name``, in order."""
        return list(dict.fromkeys(s.episode for s in self.part(name)))

    def describe(self, fps: float) -> str:
        """One line saying which episodes (or frames, for a time split) each part holds."""
        if self.in_time:
            ranges = ", ".join(
                f"{n} frames {s.start}..{s.stop - 1}" for n in PARTS for s in self.part(n)
            )
            return (
                f"one episode: split in time with a gap of {self.gap_frames / fps:.3g} s "
                f"({self.gap_frames} frames) between parts: {ranges}"
            )
        return "split by episode: " + ", ".join(
            f"{n} {self.episodes(n)}" for n in PARTS if self.part(n)
        )

    def to_dict(self) -> dict:
        """JSON-friendly form (inverse: :meth:`from_dict`)."""
        out = {n: [[s.episode, s.start, s.stop] for s in self.part(n)] for n in PARTS}
        return {**out, "in_time": self.in_time, "gap_frames": self.gap_frames}

    @classmethod
    def from_dict(cls, data: dict) -> DatasetSplit:
        try:
            parts = {n: tuple(Segment(*map(int, s)) for s in data.get(n, [])) for n in PARTS}
            return cls(
                **parts, in_time=bool(data["in_time"]), gap_frames=int(data.get("gap_frames", 0))
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"invalid recorded split {data!r}: {err}") from err


def _count(fraction: float, total: int, name: str) -> int:
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"split.{name} must be a fraction in [0, 1), got {fraction}")
    return 0 if fraction == 0 else max(1, round(fraction * total))


def _time_split(segment: Segment, val: float, test: float, gap: int) -> DatasetSplit:
    fractions = [f for f in (val, test) if f > 0]
    usable = len(segment) - gap * len(fractions)
    sizes = {"val": _count(val, usable, "val"), "test": _count(test, usable, "test")}
    sizes["train"] = usable - sizes["val"] - sizes["test"]
    if usable <= 0 or sizes["train"] < 2 or any(0 < n < 2 for n in sizes.values()):
        raise ValueError(
            f"empty split: episode {segment.episode} has {len(segment)} frames, too "
            f"few for a time split with a gap of {gap} frames; lower split.gap_s "
            "or split.test/split.val"
        )
    parts, start = {}, segment.start
    for name in PARTS:
        if sizes[name]:
            parts[name] = (Segment(segment.episode, start, start + sizes[name]),)
            start += sizes[name] + gap
    return DatasetSplit(**parts, in_time=True, gap_frames=gap)


def _check_listed(name: str, listed: Sequence[int] | None, available: list[int]) -> list[int]:
    if listed is None:
        return []
    unknown = sorted(set(listed) - set(available))
    if unknown:
        raise ValueError(
            f"split.{name}_episodes names episode(s) {unknown} that the dataset "
            f"does not have; its episodes are {available}"
        )
    return list(listed)


def split_dataset(
    episodes: Sequence[Segment],
    fps: float,
    *,
    test: float = 0.2,
    val: float = 0.0,
    seed: int = 0,
    train_episodes: Sequence[int] | None = None,
    val_episodes: Sequence[int] | None = None,
    test_episodes: Sequence[int] | None = None,
    gap_s: float = 3.0,
) -> DatasetSplit:
    """Splits a dataset's episodes into train / validation / test.

    Explicit episode lists take precedence over the fractions; a part that is not listed gets the
    remaining episodes (train first, then test). Fractions draw whole episodes with a seeded
    permutation, at least one per non-zero fraction. A single-episode dataset is split in time.

    Args:
        episodes: one :class:`Segment` per dataset episode.
        fps: frames per second (for the gap of a time split).
        test, val: fractions in ``[0, 1)`` of episodes (or of frames, for one episode).
        seed: seed of the permutation.
        train_episodes, val_episodes, test_episodes: explicit episode indices.
        gap_s: gap in seconds between the parts of a time split.

    Raises:
        ValueError: on unknown or overlapping episodes, bad fractions, or an empty training part.
    """
    by_id = {s.episode: s for s in episodes}
    ids = sorted(by_id)
    listed = {
        n: _check_listed(n, v, ids)
        for n, v in (("train", train_episodes), ("val", val_episodes), ("test", test_episodes))
    }
    if any(v is not None for v in (train_episodes, val_episodes, test_episodes)):
        if len(sum(listed.values(), [])) != len(set(sum(listed.values(), []))):
            raise ValueError(
                f"split episode lists overlap: {listed}; an episode can be in one part only"
            )
        rest = [i for i in ids if i not in set(sum(listed.values(), []))]
        if train_episodes is None:
            listed["train"], rest = rest, []
        if test_episodes is None:
            listed["test"] = rest
    elif len(ids) == 1:
        if gap_s < 0:
            raise ValueError(f"split.gap_s must be >= 0, got {gap_s}")
        return _time_split(by_id[ids[0]], val, test, round(gap_s * fps))
    else:
        n_test, n_val = _count(test, len(ids), "test"), _count(val, len(ids), "val")
        order = np.random.default_rng(seed).permutation(ids).tolist()
        listed = {
            "test": sorted(order[:n_test]),
            "val": sorted(order[n_test : n_test + n_val]),
            "train": sorted(order[n_test + n_val :]),
        }
    if not listed["train"]:
        raise ValueError(
            f"empty split: no training episode is left of the {len(ids)} episodes "
            f"{ids} (test {listed['test']}, val {listed['val']}); lower split.test / "
            "split.val or list split.train_episodes"
        )
    return DatasetSplit(**{n: tuple(by_id[i] for i in listed[n]) for n in PARTS})


def validation_folds(
    split: DatasetSplit,
    fps: float,
    *,
    folds: int = 4,
    fraction: float = 0.25,
    seed: int = 0,
    gap_s: float = 3.0,
) -> list[DatasetSplit]:
    """Validation folds carved from the training part (for tuning by cross-validation).

    With several training episodes, fold ``k`` validates on one episode and trains on the others
    (leave one episode out), for ``min(folds, episodes)`` episodes drawn with ``seed``. With one
    training episode there is one fold: its last ``fraction`` of frames validate, after a gap of
    ``gap_s`` seconds. Every fold keeps ``split.test``.

    Raises:
        ValueError: on ``folds < 1``, a fraction outside ``(0, 1)`` or a too short episode.
    """
    if folds < 1:
        raise ValueError(f"folds must be >= 1, got {folds}")
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"the validation fraction must be in (0, 1), got {fraction}")
    train = split.train
    if len(train) == 1:
        inner = _time_split(train[0], fraction, 0.0, round(gap_s * fps))
        return [
            DatasetSplit(
                inner.train, inner.val, split.test, in_time=True, gap_frames=inner.gap_frames
            )
        ]
    held = np.random.default_rng(seed).permutation(len(train))[: min(folds, len(train))]
    return [
        DatasetSplit(
            train[:k] + train[k + 1 :], (train[k],), split.test, split.in_time, split.gap_frames
        )
        for k in sorted(held.tolist())
    ]
