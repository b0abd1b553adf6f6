"""One arm drives, a model drives the other: joint-space actions for a bimanual robot.

:class:`BimanualAssist` is the control core of the LeRobot ``it2pf_assisted`` teleoperator
(``plugins/lerobot_teleoperator_it2pf``). Each control tick it takes the leader arm's joint
reading ``{key: value}`` (e.g. ``shoulder_pan.pos``) and returns the full bimanual action of the
follower robot: the leader arm's keys under ``leader_prefix`` as read, the assisted arm's keys
under ``assisted_prefix`` from the model:

1. the model's inputs are resolved from its metadata (``input_spec``, ``derived``) against the
   robot's action layout: elements of ``action`` or ``observation.state`` named by the robot's
   action keys (LeRobot records both with those names), and forward-kinematics features derived
   from them (:class:`~torch_it2pf.data.derived.ForwardKinematicsFeature`); the leader's
   reading stands for its arm's measured joints, the last command for the assisted arm's;
2. :class:`~torch_it2pf.assist.predictor.StreamingPredictor` advances one step (a NaN or
   missing leader joint gives a NaN prediction);
3. :class:`~torch_it2pf.assist.safety.SafetyLayer` limits the prediction in the model's output
   space (holds on NaN, training workspace, speed and acceleration);
4. outputs that are assisted-arm joints are commanded as they are; an output that is a derived
   end-effector position of the assisted arm is turned into its joints by one damped-least-
   squares iteration (:class:`~torch_it2pf.sim.ik.PositionIK`) from the last command.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from torch_it2pf.assist.assistant import training_workspace
from torch_it2pf.assist.predictor import StepResult, StreamingPredictor
from torch_it2pf.assist.safety import SafetyConfig, SafetyLayer
from torch_it2pf.data.derived import ForwardKinematicsFeature
from torch_it2pf.data.selection import resolve_selection, select_columns
from torch_it2pf.sim.ik import PositionIK

__all__ = ["BimanualAssist"]

_JOINT_FEATURES = ("action", "observation.state")


class BimanualAssist:
    """Leader-arm reading -> full bimanual joint action (see the module docstring).

    Args:
        predictor: the model's stream.
        leader_keys: the leader arm's action keys, e.g. ``("shoulder_pan.pos", ...)``.
        assisted_keys: the assisted arm's action keys (often the same names).
        leader_prefix, assisted_prefix: the arms' prefixes in the robot's action keys.
        start_joints: ``(len(assisted_keys),)`` posture of the assisted arm when the stream
            starts (warm start of the IK, joints the model does not predict, the safety layer's
            rest target).
        safety: thresholds of the safety layer; None commands the raw prediction.
        dt: control period (s); must match the model's.

    Raises:
        ValueError: naming the input, output or derived feature that the robot cannot give.
    """

    def __init__(
        self,
        predictor: StreamingPredictor,
        leader_keys: Sequence[str],
        assisted_keys: Sequence[str],
        leader_prefix: str,
        assisted_prefix: str,
        start_joints: Sequence[float],
        safety: SafetyConfig | None,
        dt: float | None = None,
    ) -> None:
        if dt is not None and not math.isclose(dt, predictor.dt, rel_tol=1e-6):
            raise ValueError(
                f"the model was fitted at dt = {predictor.dt} s but the loop runs "
                f"at {dt} s; record at {round(1 / predictor.dt)} fps"
            )
        self.predictor, self.dt = predictor, predictor.dt
        self._leader_read = list(leader_keys)
        self.leader_keys = [leader_prefix + k for k in leader_keys]
        self.assisted_keys = [assisted_prefix + k for k in assisted_keys]
        self.action_keys = self.leader_keys + self.assisted_keys
        if len(set(self.action_keys)) != len(self.action_keys):
            raise ValueError(f"the leader and assisted keys overlap: {self.action_keys}")
        self.start = np.asarray(start_joints, dtype=np.float64)
        if self.start.shape != (len(self.assisted_keys),) or not np.isfinite(self.start).all():
            raise ValueError(
                f"start_joints must be {len(self.assisted_keys)} finite values "
                f"({', '.join(self.assisted_keys)}), got {list(start_joints)}"
            )
        meta = predictor.metadata
        if meta.get("frames") or meta.get("context") or meta.get("clocks"):
            raise ValueError(
                f"the model uses task frames {sorted(meta.get('frames') or {})} / "
                f"context {sorted(meta.get('context') or {})} / phase clocks "
                f"{sorted(meta.get('clocks') or {})}; the assisted teleoperator has no "
                "tracker and does not apply them (use it2pf-assist, or train without "
                "frames, context and clocks)"
            )
        table = {
            k: {"shape": (len(self.action_keys),), "names": self.action_keys}
            for k in _JOINT_FEATURES
        }
        self.derived = {
            name: self._derived(name, fk, table) for name, fk in (meta.get("derived") or {}).items()
        }
        features = {**table, **{n: d.spec() for n, d in self.derived.items()}}
        self.inputs = self._resolve(meta, "input", features, predictor.n_inputs)
        self.outputs = self._resolve(meta, "output", features, predictor.n_outputs)
        self.ik, self._ik_index, self._out_index = self._output_map()
        bounds = training_workspace(meta, predictor.n_outputs)
        low, high = (
            bounds
            if bounds is not None
            else (np.full(predictor.n_outputs, -np.inf), np.full(predictor.n_outputs, np.inf))
        )
        if safety is not None:
            pad = safety.workspace_margin * (high - low)
            dims = 3 if self.ik is not None else 0
            safety = dataclasses.replace(safety, position_dims=dims)
            self.safety = SafetyLayer(safety, low - pad, high + pad, self.dt)
        else:
            self.safety = None
        self.last: StepResult | None = None
        self._command = self.start.copy()
        self._leader = np.full(len(self.leader_keys), np.nan)

    @staticmethod
    def _derived(name: str, fk: dict, table: dict) -> ForwardKinematicsFeature:
        try:
            return ForwardKinematicsFeature(name, fk["model"], fk["joints"], fk["end_link"], table)
        except ValueError as err:
            raise ValueError(
                f"the model's derived feature {name!r} ({fk}) cannot be computed "
                f"from the robot's joints {table['action']['names']}: {err}"
            ) from err

    def _resolve(self, meta: dict, role: str, features: dict, width: int) -> list:
        spec = meta.get(f"{role}_spec")
        if not spec:
            raise ValueError(
                f"model metadata lacks {role}_spec: train it with it2pf-train on a "
                "dataset recorded from this robot"
            )
        try:
            selections = resolve_selection(spec, features)
        except ValueError as err:
            raise ValueError(
                f"the model's {role} {spec} is not available from the robot: {err}. "
                "The assisted teleoperator gives elements of action / "
                "observation.state named by the robot's action keys and "
                "forward-kinematics features derived from them"
            ) from err
        if sum(len(s.indices) for s in selections) != width:
            raise ValueError(
                f"{role}_spec {spec} selects a different number of columns than the model's {width}"
            )
        return selections

    def _output_map(self) -> tuple[PositionIK | None, list[int], list[int]]:
        """``(ik, joint indices the IK commands, assisted indices of joint outputs)``."""
        names = [n for s in self.outputs for n in s.names]
        keys = {s.key for s in self.outputs}
        if keys <= set(_JOINT_FEATURES):
            wrong = [n for n in names if n not in self.assisted_keys]
            if wrong:
                raise ValueError(
                    f"the model predicts {wrong}, which are not assisted-arm joints "
                    f"{self.assisted_keys}"
                )
            return None, [], [self.assisted_keys.index(n) for n in names]
        fk = self.derived.get(next(iter(keys))) if len(keys) == 1 else None
        if fk is None or names != list(fk.names):
            raise ValueError(
                f"the model's outputs {[s.spec for s in self.outputs]} must be "
                "assisted-arm joints or one derived end-effector position x, y, z"
            )
        joints = [n for s in fk.joints for n in s.names]
        if any(j not in self.assisted_keys for j in joints):
            raise ValueError(
                f"derived output {fk.name!r} is computed from {joints}, not from "
                f"the assisted arm's joints {self.assisted_keys}"
            )
        index = [self.assisted_keys.index(j) for j in joints]
        return PositionIK(fk.chain, self.start[index]), index, []

    @property
    def command(self) -> np.ndarray:
        """The assisted arm's last joint command ``(len(assisted_keys),)``."""
        return self._command.copy()

    def warm_up(self, steps: int = 5) -> None:
        """Run ``steps`` throw-away steps (leader joints at zero), then :meth:`reset`.

        A TorchScript model optimises itself on its first calls (tens to hundreds of ms each);
        warming up before a real-time loop keeps that out of its first control ticks.
        """
        self.reset()
        for _ in range(steps):
            self(dict.fromkeys(self._leader_read, 0.0))
        self.reset()

    def reset(self) -> None:
        """Start a stream with the assisted arm at ``start_joints``."""
        self.predictor.reset()
        self._command = self.start.copy()
        self._leader = np.full(len(self.leader_keys), np.nan)
        if self.safety is not None:
            rest = (
                self.ik.forward(self.start[self._ik_index])
                if self.ik is not None
                else self.start[self._out_index]
            )
            self.safety.reset(np.clip(rest, self.safety.lower, self.safety.upper))

    def _model_input(self, joints: np.ndarray) -> np.ndarray | None:
        if not np.all(np.isfinite(joints)):
            return None
        columns = {k: joints[None] for k in _JOINT_FEATURES}
        for name, fk in self.derived.items():
            columns[name] = fk.compute(columns)
        return select_columns(columns, self.inputs)[0]

    def __call__(self, leader: dict[str, float]) -> dict[str, float]:
        """The robot action ``{key: value}`` for the leader's reading ``{leader key: value}``
        (unprefixed keys; a missing or NaN joint holds the assisted arm and repeats the
        leader's last reading)."""
        read = np.array([float(leader.get(k, np.nan)) for k in self._leader_read])
        self.last = self.predictor.step(self._model_input(np.concatenate([read, self._command])))
        y = self.last.y
        if self.safety is not None:
            y = self.safety(y, self.last.distance, self.last.width)
        elif not np.all(np.isfinite(y)):
            y = None
        if y is not None and self.ik is not None:
            self._command[self._ik_index] = self.ik.step(self._command[self._ik_index], y)
        elif y is not None:
            self._command[self._out_index] = y
        self._leader = np.where(np.isfinite(read), read, self._leader)
        return dict(
            zip(self.action_keys, [*self._leader.tolist(), *self._command.tolist()], strict=True)
        )
