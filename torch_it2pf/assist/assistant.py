"""The model-driven second limb: leader signal -> streaming prediction -> safety layer -> target.

:class:`Assistant` is what replaces the operator's second limb in
:func:`torch_it2pf.assist.runner.run_episode`: each control step (100 Hz, the dataset rate) it
reads the leader signal the model was trained on (:class:`~torch_it2pf.assist.signals.SignalMap`),
advances the model's stream by one sample (:class:`~torch_it2pf.assist.predictor.
StreamingPredictor`), writes the prediction into the follower's target (components the model does
not predict keep the follower's start pose) and passes it through the
:class:`~torch_it2pf.assist.safety.SafetyLayer`, if any. Object and goal poses (live inputs,
context features, a frame origin) come from a :class:`~torch_it2pf.sim.tracker.PoseTracker`;
``start`` context features are latched as the element-wise mean of the episode's first
``context_samples`` complete readings (the object is at rest then; the mean lowers tracker noise);
``rest`` ones follow their :class:`~torch_it2pf.data.context.RestLatch` on every reading. Until
every context has a value, and whenever a needed reading is missing, the prediction is NaN and
the safety layer holds.
"""

from __future__ import annotations

import math

import numpy as np

from torch_it2pf.assist.monitor import Calibration
from torch_it2pf.assist.predictor import StepResult, StreamingPredictor
from torch_it2pf.assist.safety import SafetyConfig, SafetyLayer
from torch_it2pf.assist.signals import SignalMap
from torch_it2pf.data.context import OriginSmoother
from torch_it2pf.sim.env import CONTROL_DT, TeleopEnv
from torch_it2pf.sim.tracker import PoseTracker

__all__ = ["Assistant", "training_workspace", "workspace_bounds"]


def training_workspace(metadata: dict, n_outputs: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-output ``(low, high)`` of the training targets recorded in a model's metadata.

    Reads ``workspace`` ``{"low", "high"}`` (``it2pf-train``) or ``workspace_bounds``
    ``{"lower", "upper"}`` (:mod:`torch_it2pf.export`); None when neither is recorded.

    Raises:
        ValueError: if the recorded bounds have the wrong length or are not ordered.
    """
    for key, (lo, hi) in (("workspace", ("low", "high")), ("workspace_bounds", ("lower", "upper"))):
        value = metadata.get(key)
        if isinstance(value, dict) and lo in value and hi in value:
            low, high = (np.asarray(value[k], dtype=np.float64) for k in (lo, hi))
            if low.shape != (n_outputs,) or high.shape != (n_outputs,) or np.any(low > high):
                raise ValueError(
                    f"metadata[{key!r}] must hold {n_outputs} ordered bounds, got {value}"
                )
            return low, high
    return None


def workspace_bounds(
    env: TeleopEnv,
    signals: SignalMap,
    metadata: dict,
    n_outputs: int,
    margin: float,
    origin: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The follower's safe box: the environment's workspace, narrowed on the predicted
    components to the training targets' range widened by ``margin`` times that range.

    A model with frames has its training range in the frames: a framed output is narrowed by
    that range shifted by its origin in ``origin (k,)`` when that is a ``start`` context value
    (constant for the episode), else (``origin`` None: not known yet, a live origin or a ``rest``
    context) not at all."""
    low, high = (np.asarray(b, dtype=np.float64).copy() for b in env.workspace["follower"])
    recorded = training_workspace(metadata, n_outputs)
    if recorded is not None:
        t_low, t_high = (b.copy() for b in recorded)
        pad = margin * (t_high - t_low)
        keep = np.ones(n_outputs, dtype=bool)
        constant = signals.constant_origin
        for col, pos in signals.frame_outputs:
            if origin is None or not constant[pos]:
                keep[col] = False
            else:
                t_low[col] += origin[pos]
                t_high[col] += origin[pos]
        idx = [i for i, k in zip(signals.output_index, keep, strict=True) if k]
        t_low, t_high, pad = t_low[keep], t_high[keep], pad[keep]
        low[idx] = np.maximum(low[idx], t_low - pad)
        high[idx] = np.minimum(high[idx], t_high + pad)
        if np.any(low > high):
            raise ValueError("the training workspace does not overlap the environment's")
    return low, high


class Assistant:
    """Drives the follower from the leader with a model (see the module docstring).

    Args:
        predictor: the model's stream.
        signals: where its inputs and outputs live in the environment's targets.
        safety: the safety layer, or None to command the raw prediction.
        tracker: where object and goal poses come from (default: exact, at once).
        frame_bounds: ``(env, metadata, margin)`` to narrow the safety box by the training range
            shifted by a constant frame origin once it is known (:meth:`build` sets it).
        context_samples: readings averaged into each ``start`` context value (>= 1).

    Attributes:
        last: the last step's :class:`~torch_it2pf.assist.predictor.StepResult`.
        raw_target: the last follower target before the safety layer, ``(d,)``.
        context: the episode's latched context values (None until read).
    """

    def __init__(
        self,
        predictor: StreamingPredictor,
        signals: SignalMap,
        safety: SafetyLayer | None = None,
        tracker: PoseTracker | None = None,
        frame_bounds: tuple | None = None,
        context_samples: int = 1,
    ) -> None:
        if context_samples < 1:
            raise ValueError(f"context_samples must be >= 1, got {context_samples}")
        self.predictor, self.signals, self.safety = predictor, signals, safety
        self.context_samples = int(context_samples)
        self._readings: list[dict[str, np.ndarray]] = []
        self._start: dict[str, np.ndarray] | None = None
        self._latches = signals.context_latches()
        self.tracker = PoseTracker() if tracker is None else tracker
        self.last: StepResult | None = None
        self.raw_target: np.ndarray | None = None
        self.context: dict[str, np.ndarray] | None = None
        self._default: np.ndarray | None = None
        self._frame_bounds = frame_bounds
        self._clocks = signals.clock_states(CONTROL_DT)
        self._origin_smoother = (
            OriginSmoother(signals.origin_smoothing, CONTROL_DT)
            if signals.origin_smoothing
            else None
        )

    @classmethod
    def build(
        cls,
        predictor: StreamingPredictor,
        env: TeleopEnv,
        config: SafetyConfig | None = None,
        calibration: Calibration | None = None,
        tracker: PoseTracker | None = None,
        context_samples: int = 1,
    ) -> Assistant:
        """Resolve the signals from the model's metadata and set up the safety layer.

        Args:
            predictor: the model's stream.
            env: the environment it will drive.
            config: safety thresholds; None turns the safety layer off.
            calibration: training-data scores; None leaves the hold tests off.
            tracker: the pose tracker (default: exact poses at once).
            context_samples: readings averaged into each context value.

        Raises:
            ValueError: on metadata that does not fit the environment, or a model fitted at
                another rate than the control loop's.
        """
        if not math.isclose(predictor.dt, CONTROL_DT, rel_tol=1e-6):
            raise ValueError(
                f"the model was fitted at dt = {predictor.dt} s but the loop runs "
                f"at {CONTROL_DT} s; retrain it on {round(1 / CONTROL_DT)} fps data"
            )
        signals = SignalMap.from_metadata(
            predictor.metadata, env.target_names, predictor.n_inputs, predictor.n_outputs
        )
        if config is None:
            return cls(predictor, signals, tracker=tracker, context_samples=context_samples)
        low, high = workspace_bounds(
            env, signals, predictor.metadata, predictor.n_outputs, config.workspace_margin
        )
        limits = (
            (math.inf, math.inf)
            if calibration is None
            else calibration.thresholds(config.ood_factor, config.uncertainty_factor)
        )
        return cls(
            predictor,
            signals,
            SafetyLayer(config, low, high, CONTROL_DT, *limits),
            tracker,
            (env, predictor.metadata, config.workspace_margin),
            context_samples,
        )

    def reset(self, obs: dict[str, np.ndarray]) -> None:
        """Start an episode from its first observation."""
        self._default = np.asarray(obs["follower_pose"], dtype=np.float64).copy()
        self.predictor.reset()
        self.tracker.reset()
        if self.safety is not None:
            self.safety.reset(self._default)
        self.last, self.raw_target, self.context = None, None, None
        self._readings, self._start = [], None
        for latch in self._latches.values():
            latch.reset()
        for clock in self._clocks:
            clock.reset()
        if self._origin_smoother is not None:
            self._origin_smoother.reset()

    def _update_context(self, leader_target, obs, readings) -> None:
        values = self.signals.read_context(obs, readings, leader_target)
        rest = {name: latch.update(values.pop(name)) for name, latch in self._latches.items()}
        if self._start is None:
            readable = {k: v for k, v in values.items() if v is not None}
            if len(readable) == len(values):
                self._readings.append(readable)
            if len(self._readings) >= self.context_samples:
                self._start = {k: np.mean([r[k] for r in self._readings], axis=0) for k in values}
        latched = {k: v for k, v in rest.items() if v is not None}
        if self._start is None or len(latched) < len(rest):
            return
        first = self.context is None
        self.context = {**self._start, **latched}
        if (
            not first
            or self.safety is None
            or self._frame_bounds is None
            or not any(self.signals.constant_origin)
        ):
            return
        origin = self.signals.origin_value(leader_target, obs, readings, self.context)
        env, metadata, margin = self._frame_bounds
        self.safety.lower, self.safety.upper = workspace_bounds(
            env, self.signals, metadata, self.predictor.n_outputs, margin, origin
        )

    def __call__(self, leader_target: np.ndarray, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The follower's target ``(d,)`` for this step, from the leader's ``(d_l,)``.

        A leader sample with NaN or inf, or a missing tracker reading the model needs, gives a
        NaN prediction (:meth:`StreamingPredictor.step`): the safety layer holds
        (``nonfinite_hold``); without one the last command is repeated.
        """
        if self._default is None:
            raise RuntimeError("call reset(obs) before the first step")
        readings = self.tracker(obs) if self.signals.needs_tracker else None
        if self.context is None or self._latches:
            self._update_context(leader_target, obs, readings)
        origin = self.signals.origin_value(leader_target, obs, readings, self.context)
        if self._origin_smoother is not None:  # the frame's smoothing_s, as in training
            origin = self._origin_smoother.update(origin)
        clocks = self.signals.tick_clocks(self._clocks, leader_target, obs, readings)
        x = self.signals.model_input(leader_target, obs, readings, self.context, origin, clocks)
        self.last = self.predictor.step(x)
        target = self.signals.compose(self.last.y, self._default, origin)
        if self.safety is not None:
            self.raw_target = target
            return self.safety(target, self.last.distance, self.last.width)
        if not np.all(np.isfinite(target)):  # no safety layer: repeat the last command
            target = self._default if self.raw_target is None else self.raw_target
        self.raw_target = target
        return target.copy()
