"""Feature selection by name, element names or index slices: ``observation.state[7:14]``.

A selection spec is a feature key, optionally followed by a bracketed, comma-separated list of
items, each an index (``3``, ``-1``), a slice (``7:14``, ``::2``) or an element name (``x``)::

    observation.leader_ee              every element
    observation.state[7:14]            elements 7..13
    observation.leader_ee[x,y,z,theta] by the names in the feature's ``names``

Several specs join with commas outside the brackets (``observation.leader_ee[x,y],action[0]``).
A key holding ``,``, ``[`` or ``]`` is quoted: ``"force[N],raw"[0:3]`` (or with ``'``). Slice
bounds beyond the feature are errors, not clamped. Specs are checked against a dataset's feature
table (``ds.meta.features``); every mistake raises a ``ValueError`` that names what exists, so
the message says how to fix it.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ColumnSelection",
    "column_labels",
    "describe_features",
    "element_names",
    "resolve_selection",
    "select_columns",
    "split_specs",
    "split_top_level",
]

_SPEC = re.compile(r"^([^\[\]]+?)(?:\[([^\[\]]*)\])?$")
_BODY = re.compile(r"^\[([^\[\]]*)\]$")
_INDEX = re.compile(r"^-?\d+$")
_SLICE = re.compile(r"^(-?\d*):(-?\d*)(?::(-?\d*))?$")


@dataclass(frozen=True)
class ColumnSelection:
    """Resolved columns of one feature.

    Attributes:
        key: the feature key, e.g. ``observation.state``.
        indices: element indices into the feature vector, in selection order.
        names: the element names of those indices.
    """

    key: str
    indices: tuple[int, ...]
    names: tuple[str, ...]

    @property
    def spec(self) -> str:
        """Canonical spec, by index slice when contiguous, e.g. ``observation.state[7:14]``."""
        first, last = self.indices[0], self.indices[-1]
        key = self.key
        if any(c in key for c in ",[]\"'") or key != key.strip():
            key = f"'{key}'" if '"' in key else f'"{key}"'
        if self.indices == tuple(range(first, last + 1)):
            return f"{key}[{first}:{last + 1}]"
        return f"{key}[{','.join(str(i) for i in self.indices)}]"


def split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside square brackets and outside a quoted key (a ``"`` or
    ``'`` that opens an item), items stripped, empties dropped."""
    depth, start, out, quote = 0, 0, [], ""
    for pos, char in enumerate(text):
        if quote:
            quote = "" if char == quote else quote
            continue
        if char in "\"'" and depth == 0 and not text[start:pos].strip():
            quote = char
            continue
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            out.append(text[start:pos])
            start = pos + 1
    out.append(text[start:])
    return [item.strip() for item in out if item.strip()]


def split_specs(specs: str | Sequence[str]) -> list[str]:
    """One spec per entry: a string is split at the commas outside brackets."""
    items = [specs] if isinstance(specs, str) else list(specs)
    out: list[str] = []
    for item in items:
        if not isinstance(item, str):
            raise ValueError(f"a feature selection must be a string, got {item!r}")
        out.extend(split_top_level(item))
    if not out:
        raise ValueError(
            "the feature selection is empty; give a feature key such as "
            "'observation.state' or 'observation.state[0:7]'"
        )
    return out


def element_names(feature: dict) -> list[str]:
    """Element names of a 1-D feature from its ``names`` (a list, a one-entry dict, or None)."""
    size = int(np.prod(feature.get("shape", (1,)))) if feature.get("shape") != () else 1
    names = feature.get("names")
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    if isinstance(names, list | tuple) and len(names) == size:
        return [str(n) for n in names]
    return [str(i) for i in range(size)]


def describe_features(features: dict[str, dict]) -> str:
    """A one-line listing ``key (size: names...)`` of the selectable features."""
    parts = []
    for key, feature in features.items():
        names = element_names(feature)
        shown = ", ".join(names) if len(names) <= 6 else f"{names[0]} .. {names[-1]}"
        parts.append(f"{key} ({len(names)}: {shown})")
    return "; ".join(parts)


def _items(key: str, body: str, names: list[str]) -> list[int]:
    size, chosen = len(names), []
    for raw in body.split(","):
        item = raw.strip()
        if _INDEX.match(item):
            index = int(item)
            if not -size <= index < size:
                raise ValueError(
                    f"{key}[{item}]: index {index} is out of range for {size} "
                    f"elements (valid {-size}..{size - 1})"
                )
            chosen.append(index % size)
        elif match := _SLICE.match(item):
            bounds = [int(g) if g not in (None, "") else None for g in match.groups()]
            for bound in bounds[:2]:
                if bound is not None and not -size <= bound <= size:
                    raise ValueError(
                        f"{key}[{item}]: slice bound {bound} is out of range for "
                        f"{size} elements (valid {-size}..{size})"
                    )
            if bounds[2] == 0:
                raise ValueError(f"{key}[{item}]: the slice step must not be 0")
            picked = list(range(size))[slice(*bounds)]
            if not picked:
                raise ValueError(
                    f"{key}[{item}] selects no elements; the feature has {size} "
                    f"(indices 0..{size - 1})"
                )
            chosen.extend(picked)
        elif item in names:
            chosen.append(names.index(item))
        else:
            raise ValueError(
                f"{key}[{item}]: no element named {item!r}; its elements are "
                f"{', '.join(names)} (or use indices 0..{size - 1})"
            )
    return chosen


def _parse_spec(spec: str) -> tuple[str, str | None]:
    """``(key, bracket body or None)`` of one spec, the key quoted or not."""
    if spec[0] in "\"'":
        close = spec.find(spec[0], 1)
        rest = spec[close + 1 :].strip() if close > 0 else None
        body = _BODY.match(rest) if rest else None
        if close > 1 and (rest == "" or body is not None):
            return spec[1:close], body.group(1) if body else None
    else:
        match = _SPEC.match(spec)
        if match is not None:
            return match.group(1).strip(), match.group(2)
    raise ValueError(
        f"cannot parse feature selection {spec!r}: expected 'key' or 'key[items]', "
        "e.g. 'observation.state[7:14]' or 'observation.leader_ee[x,y,z]' (quote a "
        "key holding , [ or ]: '\"my,key\"[0:3]')"
    )


def resolve_selection(
    specs: str | Sequence[str], features: dict[str, dict]
) -> list[ColumnSelection]:
    """Resolves specs against a feature table ``{key: {"dtype", "shape", "names"}}``.

    Args:
        specs: one spec string (commas outside brackets separate specs) or a list of them.
        features: the selectable (numeric, 1-D) features, e.g. from
            :attr:`~torch_it2pf.data.source.LeRobotSource.features`.

    Returns:
        One :class:`ColumnSelection` per spec.

    Raises:
        ValueError: on a syntax error, an unknown feature, an index out of range, an unknown
            element name, an empty slice or an element selected twice.
    """
    out, seen = [], set()
    for spec in split_specs(specs):
        key, body = _parse_spec(spec)
        if key not in features:
            raise ValueError(f"unknown feature {key!r}; available: {describe_features(features)}")
        names = element_names(features[key])
        indices = list(range(len(names))) if body is None else _items(key, body, names)
        for index in indices:
            if (key, index) in seen:
                raise ValueError(f"{spec!r} selects element {names[index]!r} of {key} twice")
            seen.add((key, index))
        out.append(ColumnSelection(key, tuple(indices), tuple(names[i] for i in indices)))
    return out


def select_columns(
    columns: dict[str, np.ndarray], selections: Sequence[ColumnSelection]
) -> np.ndarray:
    """The selected columns side by side, ``(N, k)`` float64, from ``{key: (N, size)}`` arrays."""
    blocks = [
        np.asarray(columns[s.key], dtype=np.float64).reshape(len(columns[s.key]), -1)[
            :, list(s.indices)
        ]
        for s in selections
    ]
    return np.concatenate(blocks, axis=1)


def column_labels(selections: Sequence[ColumnSelection]) -> list[str]:
    """One label per selected column: the element name, prefixed by ``key.`` where two
    selected features share a name (e.g. the ``x`` of two end-effectors)."""
    flat = [(s.key, name) for s in selections for name in s.names]
    counts: dict[str, int] = {}
    for _, name in flat:
        counts[name] = counts.get(name, 0) + 1
    return [name if counts[name] == 1 else f"{key}.{name}" for key, name in flat]
