"""Per-episode context features and task frames: what a model may know besides the leader limb.

A **context feature** ``context.NAME`` is a recorded feature read at a defined moment of each
episode and held for the rest of it, e.g. the object's placement ``observation.object_pose[x,y]``
at the episode's start (``at = "start"``), or the goal ``observation.goal_pose``. In the closed
loop it is read once from the tracker (:mod:`torch_it2pf.sim.tracker`), so the model cannot
follow what the leader does to the object afterwards (the causal-confusion trap of a live object
pose as input: README, "Task frames and context").

A **task frame** shifts selected input and output columns by an origin: a context feature (the
start-of-episode object frame) or a live input (the leader's own command, which turns the
follower's target into the plate separation). The model learns and predicts in the frame; the
loop adds the origin back. A model may have several named frames (each column in one at most);
all are named in the checkpoint metadata (``context``, ``frames``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from torch_it2pf.data.selection import ColumnSelection, resolve_selection, select_columns

__all__ = ["CONTEXT_PREFIX", "MOMENTS", "ContextFeature", "TaskFrame"]

CONTEXT_PREFIX = "context."
MOMENTS = ("start",)


class ContextFeature:
    """A recorded feature read at one moment of each episode, held for the episode.

    Args:
        name: the feature is selected as ``context.NAME`` (no ``.``, ``[``, ``]`` or ``,``).
        source: selection spec of one recorded feature, e.g. ``observation.object_pose[x,y]``.
        at: the moment it is read; ``"start"``: the episode's first frame.
        features: the dataset's feature table to resolve ``source`` against.

    Raises:
        ValueError: on a bad name, an unknown moment or a source that is not one feature.
    """

    def __init__(self, name: str, source: str, at: str, features: dict[str, dict]) -> None:
        if not name or any(c in name for c in ".[],"):
            raise ValueError(
                f"context name {name!r} must be non-empty, without '.', '[', ']' or ','"
            )
        if at not in MOMENTS:
            raise ValueError(f"context {name!r}: at must be one of {list(MOMENTS)}, got {at!r}")
        selections = resolve_selection(source, features)
        if len(selections) != 1 or selections[0].key.startswith(CONTEXT_PREFIX):
            raise ValueError(
                f"context {name!r}: source must select one recorded feature, got {source!r}"
            )
        self.name, self.at, self.selection = name, at, selections[0]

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
        """``(N, k)``: every row holds its episode's value at ``at``.

        Args:
            columns: ``{key: (N, size)}`` arrays of every dataset row.
            episodes: segments with ``start`` / ``stop`` row bounds covering the rows.
        """
        values = select_columns(columns, [self.selection])
        out = np.full_like(values, np.nan)
        for seg in episodes:
            out[seg.start : seg.stop] = values[seg.start]
        return out

    def to_dict(self) -> dict:
        """JSON record for the checkpoint metadata."""
        return {
            "source": f"{self.selection.key}[{','.join(self.selection.names)}]",
            "feature": self.selection.key,
            "names": list(self.selection.names),
            "at": self.at,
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

    Raises:
        ValueError: on a width mismatch, an element that is not an input / output of the
            model, or an input shifted by itself.
    """

    def __init__(
        self,
        origin: Sequence[str],
        input: Sequence[str],
        output: Sequence[str],
        features: dict[str, dict],
        inputs: list[ColumnSelection],
        outputs: list[ColumnSelection],
    ) -> None:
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

    def origin_values(self, columns: dict[str, np.ndarray]) -> np.ndarray:
        """``(N, k)`` origin of every row from ``{key: (N, size)}`` columns."""
        return select_columns(columns, self.origin)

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
        }
