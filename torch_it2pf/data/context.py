"""Per-episode context features and task frames: what a model may know besides the leader limb.

A **context feature** ``context.NAME`` is a recorded feature read at defined moments of each
episode and held in between, e.g. the object's placement ``observation.object_pose[x,y]`` or the
goal ``observation.goal_pose``. In the closed loop it comes from the tracker
(:mod:`torch_it2pf.sim.tracker`). The moment ``at`` is

* ``start``: the episode's first frame, held for the whole episode, so the model cannot follow
  what the leader does to the object afterwards (the causal-confusion trap of a live object pose
  as input: README, "Task frames and context");
* ``rest``: the last time the source stood still, for a task that puts an object down and picks
  it up again. A frame is still when the means of the two halves of the last ``rest_window``
  readings differ by at most ``rest_tolerance`` on every element; the value is then the mean of
  that window, and it is held while the source moves (carried, pushed) or a reading is missing.
  Until the first still window the value is the first reading. A held object that stops moving
  counts as at rest, so a pose is latched when the plates squeeze it before the lift, not while
  it is carried.

The same :class:`RestLatch` runs over the recorded frames in training and over the tracker's
readings in the loop, so both see the same rule.

A **task frame** shifts selected input and output columns by an origin: a context feature (the
start-of-episode object frame) or a live input (the leader's own command, which turns the
follower's target into the plate separation). The model learns and predicts in the frame; the
loop adds the origin back. A model may have several named frames (each column in one at most);
all are named in the checkpoint metadata (``context``, ``frames``).

A live origin carries its source's jitter into every command the loop composes with it (the
leader's tremor, for the plate separation). A frame's ``smoothing_s`` passes its origin through
:class:`OriginSmoother`, a causal first-order low-pass run per episode over the recorded frames in
training and over the loop's samples, so both shift by the same smoothed origin.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from torch_it2pf.data.selection import ColumnSelection, resolve_selection, select_columns

__all__ = [
    "CONTEXT_PREFIX",
    "DEFAULT_REST_TOLERANCE",
    "DEFAULT_REST_WINDOW",
    "MOMENTS",
    "ContextFeature",
    "OriginSmoother",
    "RestLatch",
    "TaskFrame",
]

CONTEXT_PREFIX = "context."
MOMENTS = ("start", "rest")
DEFAULT_REST_WINDOW = 20  # frames: 0.2 s at 100 Hz
DEFAULT_REST_TOLERANCE = 0.002  # source units (m): 2 cm/s between the half-window means


class RestLatch:
    """One episode's ``rest`` context value (module docstring): :meth:`reset`, then :meth:`update`
    per frame.

    Args:
        window: readings per stillness test (even, >= 2).
        tolerance: largest difference of the half-window means, ``> 0``.
    """

    def __init__(
        self, window: int = DEFAULT_REST_WINDOW, tolerance: float = DEFAULT_REST_TOLERANCE
    ) -> None:
        self.window, self.tolerance = int(window), float(tolerance)
        self.reset()

    def reset(self) -> None:
        """Start an episode: the next readable :meth:`update` sets the value."""
        self.value: np.ndarray | None = None
        self._recent: deque[np.ndarray] = deque(maxlen=self.window)

    def update(self, x: np.ndarray | None) -> np.ndarray | None:
        """The value ``(k,)`` after the reading ``x (k,)`` (None or non-finite: missing); None
        until the first reading."""
        if x is None or not np.all(np.isfinite(x)):
            return self.value
        x = np.array(x, dtype=np.float64)
        if self.value is None:
            self.value = x
        self._recent.append(x)
        if len(self._recent) == self.window:
            recent = np.stack(self._recent)
            half = self.window // 2
            if np.all(np.abs(recent[half:].mean(0) - recent[:half].mean(0)) <= self.tolerance):
                self.value = recent.mean(0)
        return self.value


class OriginSmoother:
    """Causal first-order low-pass of a frame origin ``(k,)``, one time constant per element:
    ``s_0 = o_0``, ``s_t = s_{t-1} + a (o_t - s_{t-1})`` with ``a = dt / (tau + dt)`` (``tau = 0``:
    the origin itself). :meth:`reset` per episode, then :meth:`update` per sample.

    Args:
        time_constants: ``(k,)`` ``tau`` in seconds, each finite and ``>= 0``.
        dt: sample time (s), ``> 0``.
    """

    def __init__(self, time_constants: Sequence[float], dt: float) -> None:
        tau = np.asarray(time_constants, dtype=np.float64).reshape(-1)
        if not (np.all(np.isfinite(tau)) and np.all(tau >= 0)):
            raise ValueError(f"smoothing time constants must be finite and >= 0, got {tau}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"the sample time must be > 0, got {dt}")
        self.gain = dt / (tau + dt)
        self.reset()

    def reset(self) -> None:
        """Start an episode: the next finite sample is the value."""
        self.value: np.ndarray | None = None

    def update(self, x: np.ndarray | None) -> np.ndarray | None:
        """The smoothed origin ``(k,)`` after ``x (k,)``; None (the state kept) when ``x`` is
        None or not finite, so a missing sample stays missing."""
        if x is None or not np.all(np.isfinite(x)):
            return None
        x = np.asarray(x, dtype=np.float64)
        if self.value is None:
            self.value = x.copy()
        else:  # tau = 0 (gain 1) passes the origin through exactly
            self.value = np.where(self.gain == 1.0, x, self.value + self.gain * (x - self.value))
        return self.value.copy()


def run_per_episode(causal, values: np.ndarray, episodes: Sequence) -> np.ndarray:
    """``(N, k)``: a causal per-sample filter (``reset()``, ``update(x) -> value or None``: a
    :class:`RestLatch` or :class:`OriginSmoother`) run over the rows ``values (N, k)`` of each
    episode (segments with ``start`` / ``stop`` row bounds), reset at each; NaN where None."""
    out = np.full_like(values, np.nan)
    for seg in episodes:
        causal.reset()
        for row in range(seg.start, seg.stop):
            value = causal.update(values[row])
            if value is not None:
                out[row] = value
    return out


class ContextFeature:
    """A recorded feature read at defined moments of each episode, held in between.

    Args:
        name: the feature is selected as ``context.NAME`` (no ``.``, ``[``, ``]`` or ``,``).
        source: selection spec of one recorded feature, e.g. ``observation.object_pose[x,y]``.
        at: the moment it is read (module docstring): ``start`` or ``rest``.
        features: the dataset's feature table to resolve ``source`` against.
        rest_window: ``rest``: frames per stillness test (even, >= 2).
        rest_tolerance: ``rest``: largest difference of the half-window means (source units).

    Raises:
        ValueError: on a bad name, moment, window or tolerance, or a source that is not one
            feature.
    """

    def __init__(
        self,
        name: str,
        source: str,
        at: str,
        features: dict[str, dict],
        rest_window: int = DEFAULT_REST_WINDOW,
        rest_tolerance: float = DEFAULT_REST_TOLERANCE,
    ) -> None:
        if not name or any(c in name for c in ".[],"):
            raise ValueError(
                f"context name {name!r} must be non-empty, without '.', '[', ']' or ','"
            )
        if at not in MOMENTS:
            raise ValueError(f"context {name!r}: at must be one of {list(MOMENTS)}, got {at!r}")
        if int(rest_window) != rest_window or rest_window < 2 or rest_window % 2:
            raise ValueError(
                f"context {name!r}: rest_window must be an even number of frames >= 2,"
                f" got {rest_window}"
            )
        if not rest_tolerance > 0:
            raise ValueError(f"context {name!r}: rest_tolerance must be > 0, got {rest_tolerance}")
        self.rest_window, self.rest_tolerance = int(rest_window), float(rest_tolerance)
        selections = resolve_selection(source, features)
        if len(selections) != 1 or selections[0].key.startswith(CONTEXT_PREFIX):
            raise ValueError(
                f"context {name!r}: source must select one recorded feature, got {source!r}"
            )
        self.name, self.at, self.selection = name, at, selections[0]

    @classmethod
    def from_record(cls, name: str, record: dict, features: dict[str, dict]) -> ContextFeature:
        """The context a checkpoint's metadata records (inverse of :meth:`to_dict`)."""
        kept = {k: record[k] for k in ("rest_window", "rest_tolerance") if k in record}
        return cls(name, record["source"], record.get("at", "start"), features, **kept)

    def latch(self) -> RestLatch:
        """A running ``rest`` value (the closed loop latches a ``start`` value once itself)."""
        return RestLatch(self.rest_window, self.rest_tolerance)

    @property
    def key(self) -> str:
        """The selectable key, ``context.NAME``."""
        return CONTEXT_PREFIX + self.name

    def spec(self) -> dict:
        """Feature-table entry of ``context.NAME`` (the source's element names)."""
        return {
            "dtype": "float64",
            "shape": (len(self.selection.names),),
            "names": list(self.selection.names),
        }

    def compute(self, columns: dict[str, np.ndarray], episodes: Sequence) -> np.ndarray:
        """``(N, k)``: every row holds its episode's value at that frame, run causally.

        Args:
            columns: ``{key: (N, size)}`` arrays of every dataset row.
            episodes: segments with ``start`` / ``stop`` row bounds covering the rows.
        """
        values = select_columns(columns, [self.selection])
        if self.at == "start":
            out = np.full_like(values, np.nan)
            for seg in episodes:
                out[seg.start : seg.stop] = values[seg.start]
            return out
        return run_per_episode(self.latch(), values, episodes)

    def to_dict(self) -> dict:
        """JSON record for the checkpoint metadata."""
        return {
            "source": f"{self.selection.key}[{','.join(self.selection.names)}]",
            "feature": self.selection.key,
            "names": list(self.selection.names),
            "at": self.at,
            **(
                {"rest_window": self.rest_window, "rest_tolerance": self.rest_tolerance}
                if self.at == "rest"
                else {}
            ),
        }


def _columns_of(
    spec: Sequence[str], features: dict[str, dict], chosen: list[ColumnSelection], role: str
) -> tuple[int, ...]:
    """Positions of the elements of ``spec`` among the ``chosen`` selections' columns."""
    flat = [(s.key, i) for s in chosen for i in s.indices]
    out = []
    for sel in resolve_selection(list(spec), features):
        for i, name in zip(sel.indices, sel.names, strict=True):
            if (sel.key, i) not in flat:
                raise ValueError(
                    f"frame.{role}: {sel.key}[{name}] is not one of the model's {role}s"
                )
            out.append(flat.index((sel.key, i)))
    return tuple(out)


class TaskFrame:
    """Input and output columns expressed relative to an origin (see the module docstring).

    Args:
        origin: selection spec(s) of the origin, ``k`` elements (a context or a live feature).
        input, output: specs of the shifted input / output elements, ``k`` each in origin order
            (either may be empty, not both).
        features: the feature table (context features included).
        inputs, outputs: the model's resolved input and output selections.
        smoothing_s: time constant (s) of the origin's causal low-pass, :class:`OriginSmoother`
            (0: the origin as read).

    Raises:
        ValueError: on a width mismatch, an element that is not an input / output of the
            model, an input shifted by itself, or a negative or non-finite ``smoothing_s``.
    """

    def __init__(
        self,
        origin: Sequence[str],
        input: Sequence[str],
        output: Sequence[str],
        features: dict[str, dict],
        inputs: list[ColumnSelection],
        outputs: list[ColumnSelection],
        smoothing_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(smoothing_s) and smoothing_s >= 0):
            raise ValueError(f"frame smoothing_s must be finite and >= 0 s, got {smoothing_s}")
        self.smoothing_s = float(smoothing_s)
        if not origin or not (input or output):
            raise ValueError(
                "a frame needs an origin and input and/or output elements to shift,"
                " e.g. origin 'context.object_start[x,y]', output "
                "'action[follower_x,follower_y]'"
            )
        self.origin = resolve_selection(list(origin), features)
        self.input_spec, self.output_spec = list(input), list(output)
        width = sum(len(s.indices) for s in self.origin)
        self.input_columns = _columns_of(input, features, inputs, "input") if input else ()
        self.output_columns = _columns_of(output, features, outputs, "output") if output else ()
        for role, cols in (("input", self.input_columns), ("output", self.output_columns)):
            if cols and len(cols) != width:
                raise ValueError(
                    f"frame.{role} shifts {len(cols)} elements but the origin has {width}"
                )
        own = {(s.key, i) for s in self.origin for i in s.indices}
        flat = [(s.key, i) for s in inputs for i in s.indices]
        if any(flat[c] in own for c in self.input_columns):
            raise ValueError("frame.input shifts an origin element by itself (it would be 0)")

    @property
    def origin_width(self) -> int:
        return sum(len(s.indices) for s in self.origin)

    def origin_values(
        self, columns: dict[str, np.ndarray], episodes: Sequence, dt: float
    ) -> np.ndarray:
        """``(N, k)`` origin of every row from ``{key: (N, size)}`` columns; with
        ``smoothing_s`` run through :class:`OriginSmoother` per episode (segments with ``start``
        / ``stop`` row bounds, sample time ``dt``)."""
        values = select_columns(columns, self.origin)
        if not self.smoothing_s:
            return values
        smoother = OriginSmoother([self.smoothing_s] * self.origin_width, dt)
        return run_per_episode(smoother, values, episodes)

    def apply(
        self, x: np.ndarray, y: np.ndarray, origin: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(x, y)`` ``(N, n)``, ``(N, p)`` with the framed columns minus ``origin (N, k)``."""
        x, y = np.array(x, dtype=np.float64), np.array(y, dtype=np.float64)
        if self.input_columns:
            x[:, list(self.input_columns)] -= origin
        if self.output_columns:
            y[:, list(self.output_columns)] -= origin
        return x, y

    def to_dict(self) -> dict:
        """JSON record for the checkpoint metadata: origin by feature and element names."""
        return {
            "origin": [{"feature": s.key, "names": list(s.names)} for s in self.origin],
            "origin_spec": [f"{s.key}[{','.join(s.names)}]" for s in self.origin],
            "input": self.input_spec,
            "output": self.output_spec,
            "input_columns": list(self.input_columns),
            "output_columns": list(self.output_columns),
            **({"smoothing_s": self.smoothing_s} if self.smoothing_s else {}),
        }
