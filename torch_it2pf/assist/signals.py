"""Which simulator signals a model reads and writes, from the features its metadata names.

A checkpoint written by ``it2pf-train`` (or :mod:`torch_it2pf.assist.experiment`) records the
LeRobot features it was fitted on (:mod:`torch_it2pf.data.recording`): ``input_spec`` /
``output_spec`` (or ``input_features`` with ``input_names``), its ``context`` features and its
``frames`` (:mod:`torch_it2pf.data.context`). In the loop every input element comes from:

* ``action`` elements ``leader_<c>``: the leader's commanded target (what the operator's
  interface reads); ``observation.leader_ee`` elements ``<c>``: its measured pose;
* ``observation.object_pose`` / ``observation.goal_pose``: the tracker's live reading
  (:mod:`torch_it2pf.sim.tracker`); a live object pose is the causal-confusion trap (README);
* ``context.NAME``: the context's source read at the moments the checkpoint names
  (``start``: the first reading of the episode, then held; ``rest``: the last still window of
  readings, :class:`~torch_it2pf.data.context.RestLatch`);
* ``clock.NAME``: a phase clock (:mod:`torch_it2pf.data.clock`) run by the loop from its own
  steps and, for a ``dwell`` clock, the leader's samples.

Outputs ``action`` elements ``follower_<c>`` (the commanded target) or ``observation.follower_ee``
elements ``<c>`` (the reached pose) are written into component ``c`` of the follower's target,
after their frame's origin is added back. Follower components the model does not predict (the
tools' roll) keep the follower's pose at the start of the episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from torch_it2pf.data.clock import CLOCK_PREFIX, ClockState, PhaseClock
from torch_it2pf.data.context import CONTEXT_PREFIX, ContextFeature, RestLatch
from torch_it2pf.data.selection import resolve_selection

__all__ = ["INPUT_SOURCES", "LIVE_TRACKED", "OUTPUT_KEYS", "SignalMap", "loop_features"]

INPUT_SOURCES = {"action": "leader_target", "observation.leader_ee": "leader_pose"}
LIVE_TRACKED = {"observation.object_pose": "object_pose", "observation.goal_pose": "goal_pose"}
OUTPUT_KEYS = ("action", "observation.follower_ee")
_POSE_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]

Block = tuple[str, tuple[int, ...]]  # (source, indices into that source's vector)


def loop_features(
    target_names: dict[str, tuple[str, ...]],
    context: dict | None = None,
    clocks: dict | None = None,
) -> dict:
    """The feature table the loop can serve: recorded features by their element names, plus the
    checkpoint's ``context`` records as ``context.NAME`` and its ``clocks`` as ``clock.NAME``."""
    lead, follow = list(target_names["leader"]), list(target_names["follower"])
    table = {
        "action": [f"leader_{n}" for n in lead] + [f"follower_{n}" for n in follow],
        "observation.leader_ee": lead,
        "observation.follower_ee": follow,
        **{key: _POSE_NAMES for key in LIVE_TRACKED},
    }
    for name, record in (context or {}).items():
        table[CONTEXT_PREFIX + name] = list(record["names"])
    for name in clocks or {}:
        table[CLOCK_PREFIX + name] = PhaseClock.spec()["names"]
    return {k: {"dtype": "float64", "shape": (len(v),), "names": v} for k, v in table.items()}


def _specs(metadata: dict, role: str) -> list[str]:
    spec = metadata.get(f"{role}_spec")
    if spec:
        return [spec] if isinstance(spec, str) else list(spec)
    keys, names = metadata.get(f"{role}_features"), metadata.get(f"{role}_names")
    if not keys or not names:
        raise ValueError(
            f"model metadata lacks {role}_spec or {role}_features / {role}_names: "
            "train it with it2pf-train, or set model.metadata to the LeRobot "
            "feature keys and element names it was fitted on"
        )
    keys = [keys] if isinstance(keys, str) else list(keys)
    if len(keys) != 1:
        raise ValueError(f"{role}_features {keys} must be one key when no {role}_spec is recorded")
    return [f"{keys[0]}[{','.join(str(n).removeprefix(keys[0] + '.') for n in names)}]"]


def _block(key: str, names: tuple[str, ...], target_names: dict, context: dict, role: str) -> Block:
    """Where the elements ``names`` of feature ``key`` come from in the loop."""
    if key in ("action", "observation.leader_ee", "observation.follower_ee"):
        limb = "leader" if role == "input" else "follower"
        prefix = f"{limb}_" if key == "action" else ""
        if (role, key) in (
            ("input", "observation.follower_ee"),
            ("output", "observation.leader_ee"),
        ):
            raise ValueError(f"{key} cannot be a model {role} in the closed loop")
        index = []
        for name in names:
            if not name.startswith(prefix) or name.removeprefix(prefix) not in target_names[limb]:
                raise ValueError(
                    f"{role} element {name!r} of {key} is not a component of the "
                    f"{limb} target {list(target_names[limb])}"
                )
            index.append(target_names[limb].index(name.removeprefix(prefix)))
        source = {
            "action": "leader_target",
            "observation.leader_ee": "leader_pose",
            "observation.follower_ee": "follower",
        }[key]
        return (source if role == "input" else "follower"), tuple(index)
    if role == "output":
        raise ValueError(
            f"output feature {key!r} cannot drive the follower; valid: {list(OUTPUT_KEYS)}"
        )
    if key in LIVE_TRACKED:
        return f"tracked:{LIVE_TRACKED[key]}", tuple(_POSE_NAMES.index(n) for n in names)
    if key.startswith(CONTEXT_PREFIX) and key.removeprefix(CONTEXT_PREFIX) in context:
        name = key.removeprefix(CONTEXT_PREFIX)
        return f"context:{name}", tuple(list(context[name]["names"]).index(n) for n in names)
    if key.startswith(CLOCK_PREFIX):
        return f"clock:{key.removeprefix(CLOCK_PREFIX)}", (0,)
    raise ValueError(
        f"input feature {key!r} is not available in the closed loop; valid: "
        f"{[*INPUT_SOURCES, *LIVE_TRACKED]} and the checkpoint's context.NAME and clock.NAME"
    )


@dataclass(frozen=True)
class SignalMap:
    """Model input and output components in the loop's signals (see the module docstring).

    Attributes:
        input_source: ``"leader_target"`` or ``"leader_pose"``: the first input block's source.
        input_index: ``(n_0,)`` indices of that block into the leader's target components.
        output_index: ``(p,)`` indices into the follower's target components.
        follower_dim: length of the follower's target.
        output_key: the LeRobot feature the outputs come from.
        blocks: every input block ``(source, indices)`` in input order (default: the first).
        context: ``(name, source, indices, feature)`` of each context feature (``feature``: its
            :class:`~torch_it2pf.data.context.ContextFeature`, which names the moment).
        origin: the frames' origin blocks, concatenated into one origin vector (``()``: none).
        frame_inputs, frame_outputs: ``(column, origin position)`` of every shifted input /
            output column.
        origin_smoothing: per origin position, its frame's ``smoothing_s`` (s; ``()``: none).
        clocks: ``(clock, source block)`` of each phase clock (the source ``("", ())`` for an
            ``elapsed`` clock).
    """

    input_source: str
    input_index: tuple[int, ...]
    output_index: tuple[int, ...]
    follower_dim: int
    output_key: str = "action"
    blocks: tuple[Block, ...] = field(default=())
    context: tuple[tuple[str, str, tuple[int, ...], ContextFeature], ...] = field(default=())
    origin: tuple[Block, ...] = field(default=())
    frame_inputs: tuple[tuple[int, int], ...] = field(default=())
    frame_outputs: tuple[tuple[int, int], ...] = field(default=())
    clocks: tuple[tuple[PhaseClock, Block], ...] = field(default=())
    origin_smoothing: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.blocks:
            object.__setattr__(self, "blocks", ((self.input_source, tuple(self.input_index)),))

    @classmethod
    def from_metadata(
        cls, metadata: dict, target_names: dict[str, tuple[str, ...]], n_inputs: int, n_outputs: int
    ) -> SignalMap:
        """Resolve a model's metadata against an environment's ``target_names``.

        Raises:
            ValueError: naming the missing or unknown feature or element, or a width mismatch.
        """
        context = metadata.get("context") or {}
        clock_records = metadata.get("clocks") or {}
        table = loop_features(target_names, context, clock_records)
        blocks, outputs = [], []
        for role, into, width in (("input", blocks, n_inputs), ("output", outputs, n_outputs)):
            selections = resolve_selection(_specs(metadata, role), table)
            for s in selections:
                into.append(_block(s.key, s.names, target_names, context, role))
            got = sum(len(i) for _, i in into)
            if got != width:
                raise ValueError(
                    f"the {role} selection has {got} names but the model has {width} {role}s"
                )
        out_keys = {s.key for s in resolve_selection(_specs(metadata, "output"), table)}
        if len(out_keys) != 1:
            raise ValueError(f"outputs must come from one feature, got {sorted(out_keys)}")
        out_index = tuple(i for _, idx in outputs for i in idx)
        if len(set(out_index)) != len(out_index):
            raise ValueError(f"output names repeat a follower component: {out_index}")
        ctx = []
        for name, record in context.items():
            sel = resolve_selection(record["source"], table)[0]
            source, index = _block(sel.key, sel.names, target_names, {}, "input")
            ctx.append((name, source, index, ContextFeature.from_record(name, record, table)))
        clocks = []
        for name, record in clock_records.items():
            clock = PhaseClock.from_record(name, record, table)
            block: Block = ("", ())
            if clock.selection is not None:
                sel = clock.selection
                block = _block(sel.key, sel.names, target_names, {}, "input")
            clocks.append((clock, block))
        origin, shifted, offset, smoothing = [], {"input": [], "output": []}, 0, []
        for frame in (metadata.get("frames") or {}).values():
            origin += [
                _block(o["feature"], tuple(o["names"]), target_names, context, "input")
                for o in frame["origin"]
            ]
            smoothing += [float(frame.get("smoothing_s", 0.0))] * sum(
                len(o["names"]) for o in frame["origin"]
            )
            for role in shifted:
                shifted[role] += [
                    (int(c), offset + k) for k, c in enumerate(frame.get(f"{role}_columns", ()))
                ]
            offset = sum(len(i) for _, i in origin)
        first = next((b for b in blocks if b[0] in INPUT_SOURCES.values()), blocks[0])
        return cls(
            first[0],
            first[1],
            out_index,
            len(target_names["follower"]),
            out_keys.pop(),
            tuple(blocks),
            tuple(ctx),
            tuple(origin),
            tuple(shifted["input"]),
            tuple(shifted["output"]),
            tuple(clocks),
            tuple(smoothing) if any(smoothing) else (),
        )

    @property
    def needs_tracker(self) -> bool:
        """Whether an input, context or origin is read from the tracker."""
        sources = [s for s, _ in self.blocks + self.origin] + [s for _, s, _, _ in self.context]
        return any(s.startswith("tracked:") for s in sources)

    @property
    def constant_origin(self) -> tuple[bool, ...]:
        """Per origin position: whether it is a ``start`` context value (fixed for the episode)."""
        fixed = {f"context:{name}" for name, _, _, f in self.context if f.at == "start"}
        return tuple(s in fixed for s, idx in self.origin for _ in idx)

    @property
    def live_object(self) -> bool:
        """Whether the model reads the object's live pose (the causal-confusion trap)."""
        return any(s == "tracked:object_pose" for s, _ in self.blocks + self.origin)

    def read_context(
        self,
        obs: dict[str, np.ndarray],
        readings: dict | None,
        leader_target: np.ndarray | None = None,
    ) -> dict[str, np.ndarray | None]:
        """Every context feature's source reading now (None where not readable this step)."""
        return {
            name: self._read(source, index, leader_target, obs, readings, {})
            for name, source, index, _ in self.context
        }

    def context_latches(self) -> dict[str, RestLatch]:
        """One running value per ``rest`` context feature (``start`` ones are latched once)."""
        return {name: f.latch() for name, _, _, f in self.context if f.at == "rest"}

    def clock_states(self, dt: float) -> list[ClockState]:
        """One running clock per phase clock, in :attr:`clocks` order."""
        return [clock.state(dt) for clock, _ in self.clocks]

    def tick_clocks(
        self, states: list[ClockState], leader_target, obs, readings=None
    ) -> dict[str, np.ndarray]:
        """Advance every clock by one step; their values ``{name: (1,)}`` now."""
        out = {}
        for (clock, (source, index)), state in zip(self.clocks, states, strict=True):
            x = self._read(source, index, leader_target, obs, readings, {}) if source else None
            out[clock.name] = np.array([state.update(x)])
        return out

    @staticmethod
    def _read(
        source: str, index: tuple[int, ...], leader_target, obs, readings, context, clocks=None
    ) -> np.ndarray | None:
        if source == "leader_target":
            vec = leader_target
        elif source == "leader_pose":
            vec = obs.get("leader_pose")
        elif source.startswith("tracked:"):
            vec = None if readings is None else readings.get(source.removeprefix("tracked:"))
        elif source.startswith("clock:"):
            vec = (clocks or {}).get(source.removeprefix("clock:"))
        else:
            vec = (context or {}).get(source.removeprefix("context:"))
        return None if vec is None else np.asarray(vec, dtype=np.float64)[list(index)]

    def _gather(
        self, blocks, leader_target, obs, readings, context, clocks=None
    ) -> np.ndarray | None:
        parts = [self._read(s, i, leader_target, obs, readings, context, clocks) for s, i in blocks]
        return None if any(p is None for p in parts) else np.concatenate(parts)

    def origin_value(
        self,
        leader_target: np.ndarray | None,
        obs: dict[str, np.ndarray],
        readings: dict | None = None,
        context: dict | None = None,
    ) -> np.ndarray | None:
        """The frames' origin ``(k,)`` now (``(0,)`` without frames); None when unreadable."""
        if not self.origin:
            return np.zeros(0)
        return self._gather(self.origin, leader_target, obs, readings, context)

    def model_input(
        self,
        leader_target: np.ndarray | None,
        obs: dict[str, np.ndarray],
        readings: dict | None = None,
        context: dict | None = None,
        origin: np.ndarray | None = None,
        clocks: dict | None = None,
    ) -> np.ndarray | None:
        """The model's input ``(n,)`` at this step (in the frame); None when a sample is
        missing (the leader's, a tracker reading, the context or the origin). ``clocks``: the
        phase clocks' values (:meth:`tick_clocks`)."""
        x = self._gather(self.blocks, leader_target, obs, readings, context, clocks)
        if x is None or not self.frame_inputs:
            return x
        if origin is None:
            return None
        for col, pos in self.frame_inputs:
            x[col] -= origin[pos]
        return x

    def compose(
        self, y: np.ndarray, default: np.ndarray, origin: np.ndarray | None = None
    ) -> np.ndarray:
        """The follower's full target: ``default (d,)`` with the predicted ``y (p,)`` written in,
        the frames' ``origin (k,)`` added back to the framed outputs (NaN when it is None)."""
        target = np.array(default, dtype=np.float64)
        if target.shape != (self.follower_dim,):
            raise ValueError(f"default must have shape ({self.follower_dim},), got {target.shape}")
        y = np.array(y, dtype=np.float64)
        for col, pos in self.frame_outputs:
            y[col] += np.nan if origin is None else origin[pos]
        target[list(self.output_index)] = y
        return target

    def predicted(self, target: np.ndarray) -> np.ndarray:
        """The model-predicted components ``(..., p)`` of follower targets ``(..., d)``."""
        return np.asarray(target)[..., list(self.output_index)]
