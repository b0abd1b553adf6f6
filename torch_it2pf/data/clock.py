"""Phase clocks: causal time signals a model may read where the limb's pose does not tell the phase.

In the peg transfer the main tool waits still at the handover point while the assistant descends
and closes, and it ends where it started while the assistant is at the target peg: nothing in
the main tool's present pose says how far the task has gone. A **phase clock** ``clock.NAME`` is a
one-column signal (``seconds``) computed from the episode's own past only, so the closed loop can
compute it exactly as the trainer did, and the follower cannot drive it (no causal confusion:
README, "Task frames and context"):

* ``elapsed``: seconds since the episode's first frame, ``t_k = k dt``;
* ``dwell``: seconds the ``source`` (the leader's position, e.g. ``action[leader_x,leader_y,
  leader_z]``) has stayed within ``radius`` of its rest *anchor*. A sample farther than ``radius``
  from the anchor starts a new rest there and restarts the clock at 0; a non-finite sample (a
  dropped leader reading) leaves the anchor and lets the clock run on. The anchor is, by
  ``anchor``:

  - ``mean`` (the default): the mean of the samples since the rest began. Tremor averages out
    of it, so a tool trembling by +-1 mm about a still point stays at rest under a 2 mm radius;
  - ``first``: the rest's first sample (checkpoints written before the option read this way).
    That sample lies anywhere in the tremor, and a tremor of +-1 mm then reaches 2 mm from it:
    in the shipped peg transfer it restarted the clock 20 times in 16 episodes while the main
    tool held still at the handover (10 with ``mean``), and in the closed loop one such restart
    read as "the main tool has just arrived" and opened the assistant's jaws on the ring.

Both saturate at ``cap`` seconds (the clock then holds), so a long wait never leaves the training
range by more than the model's own input saturation allows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from torch_it2pf.data.context import CONTEXT_PREFIX
from torch_it2pf.data.selection import resolve_selection, select_columns

__all__ = [
    "CLOCK_KINDS",
    "CLOCK_PREFIX",
    "DEFAULT_ANCHOR",
    "DEFAULT_CAP",
    "DEFAULT_RADIUS",
    "DWELL_ANCHORS",
    "ClockState",
    "PhaseClock",
]

CLOCK_PREFIX = "clock."
CLOCK_KINDS = ("elapsed", "dwell")
DWELL_ANCHORS = ("mean", "first")
DEFAULT_ANCHOR = "mean"  # records without an anchor predate the option: "first"
DEFAULT_RADIUS = 0.002  # dwell's rest radius, m: above a surgical tool's tremor
DEFAULT_CAP = 60.0  # s


class ClockState:
    """One episode's running clock (module docstring): :meth:`reset`, then :meth:`update` per frame.

    Args:
        kind: ``elapsed`` or ``dwell``.
        dt: sample time in seconds, ``> 0``.
        radius: ``dwell``'s rest radius in the source's units, ``> 0``.
        cap: the largest value, seconds, ``> 0``.
        anchor: ``dwell``'s rest anchor, ``mean`` or ``first`` (module docstring).
    """

    def __init__(
        self, kind: str, dt: float, radius: float, cap: float, anchor: str = DEFAULT_ANCHOR
    ) -> None:
        self.kind, self.dt, self.radius, self.cap = kind, float(dt), float(radius), float(cap)
        self.mean_anchor = anchor == "mean"
        self.reset()

    def reset(self) -> None:
        """Start an episode: the next :meth:`update` returns 0."""
        self.value: float | None = None
        self.anchor: np.ndarray | None = None
        self.rest_samples = 0

    def update(self, x: np.ndarray | None = None) -> float:
        """The clock at this frame, from the source sample ``x (k,)`` (``elapsed``: unused)."""
        if self.value is None:
            self.value = 0.0
        else:
            self.value = min(self.value + self.dt, self.cap)
        if self.kind == "dwell" and x is not None and np.all(np.isfinite(x)):
            if self.anchor is None or np.linalg.norm(x - self.anchor) > self.radius:
                self.anchor, self.value, self.rest_samples = np.array(x, dtype=np.float64), 0.0, 1
            elif self.mean_anchor:
                self.rest_samples += 1
                self.anchor += (x - self.anchor) / self.rest_samples
        return self.value


class PhaseClock:
    """A phase clock ``clock.NAME`` of a dataset (module docstring).

    Args:
        name: the clock is selected as ``clock.NAME`` (no ``.``, ``[``, ``]`` or ``,``).
        kind: ``elapsed`` or ``dwell``.
        features: the dataset's feature table to resolve ``source`` against.
        source: ``dwell`` only: selection spec of one recorded feature's elements, the limb's
            position (e.g. ``action[leader_x,leader_y,leader_z]``).
        radius: ``dwell``'s rest radius in the source's units (default 2 mm), ``> 0``.
        cap: the clock's largest value in seconds, ``> 0``.
        anchor: ``dwell``'s rest anchor, ``mean`` or ``first`` (module docstring).

    Raises:
        ValueError: on a bad name, kind, source, radius, cap or anchor.
    """

    def __init__(
        self,
        name: str,
        kind: str,
        features: dict[str, dict],
        source: str = "",
        radius: float = DEFAULT_RADIUS,
        cap: float = DEFAULT_CAP,
        anchor: str = DEFAULT_ANCHOR,
    ) -> None:
        if not name or any(c in name for c in ".[],"):
            raise ValueError(f"clock name {name!r} must be non-empty, without '.', '[', ']' or ','")
        if kind not in CLOCK_KINDS:
            raise ValueError(
                f"clock {name!r}: kind must be one of {list(CLOCK_KINDS)}, got {kind!r}"
            )
        if not radius > 0 or not cap > 0:
            raise ValueError(f"clock {name!r}: radius and cap must be > 0, got {radius}, {cap}")
        if anchor not in DWELL_ANCHORS:
            raise ValueError(
                f"clock {name!r}: anchor must be one of {list(DWELL_ANCHORS)}, got {anchor!r}"
            )
        self.name, self.kind, self.radius, self.cap = name, kind, float(radius), float(cap)
        self.anchor = anchor
        self.selection = None
        if kind == "dwell":
            selections = resolve_selection(source, features) if source else []
            if len(selections) != 1 or selections[0].key.startswith((CONTEXT_PREFIX, CLOCK_PREFIX)):
                raise ValueError(
                    f"clock {name!r}: a dwell clock needs source, one recorded feature's "
                    f"elements (e.g. 'action[leader_x,leader_y,leader_z]'), got {source!r}"
                )
            self.selection = selections[0]
        elif source:
            raise ValueError(f"clock {name!r}: an elapsed clock takes no source, got {source!r}")

    @classmethod
    def from_record(cls, name: str, record: dict, features: dict[str, dict]) -> PhaseClock:
        """The clock a checkpoint's metadata records (inverse of :meth:`to_dict`)."""
        return cls(name, features=features, **cls.record_arguments(record))

    @staticmethod
    def record_arguments(record: dict) -> dict:
        """The constructor's keyword arguments a metadata record gives (``kind``, ``source``,
        ``radius``, ``cap``, ``anchor``); a dwell record without ``anchor`` predates the option
        and reads as ``first``."""
        kept = {k: record[k] for k in ("kind", "source", "radius", "cap", "anchor") if k in record}
        if record["kind"] == "dwell":
            kept.setdefault("anchor", "first")
        return kept

    @property
    def key(self) -> str:
        """The selectable key, ``clock.NAME``."""
        return CLOCK_PREFIX + self.name

    @staticmethod
    def spec() -> dict:
        """Feature-table entry of ``clock.NAME``: one column, ``seconds``."""
        return {"dtype": "float64", "shape": (1,), "names": ["seconds"]}

    def state(self, dt: float) -> ClockState:
        """A running clock for the closed loop."""
        return ClockState(self.kind, dt, self.radius, self.cap, self.anchor)

    def compute(self, columns: dict[str, np.ndarray], episodes: Sequence, dt: float) -> np.ndarray:
        """``(N, 1)``: the clock at every dataset row, run causally through each episode.

        Args:
            columns: ``{key: (N, size)}`` arrays of every dataset row (the source's among them).
            episodes: segments with ``start`` / ``stop`` row bounds covering the rows.
            dt: sample time in seconds.
        """
        n = max((seg.stop for seg in episodes), default=0)
        source = None if self.selection is None else select_columns(columns, [self.selection])
        out = np.full((n, 1), np.nan)
        clock = self.state(dt)
        for seg in episodes:
            clock.reset()
            for row in range(seg.start, seg.stop):
                out[row, 0] = clock.update(None if source is None else source[row])
        return out

    def to_dict(self) -> dict:
        """JSON record for the checkpoint metadata."""
        record = {"kind": self.kind, "cap": self.cap}
        if self.selection is not None:
            source = f"{self.selection.key}[{','.join(self.selection.names)}]"
            record.update(
                source=source, feature=self.selection.key, radius=self.radius, anchor=self.anchor
            )
        return record
