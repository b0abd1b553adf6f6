"""Safety layer between a model's predicted target and the assisted limb's controller.

Every control step the layer turns a candidate target ``(d,)`` into the commanded one, in order:

1. **hold** - if the prediction is not finite (``nonfinite_hold``), the leader input is out of the
   training distribution (``distance > max_distance``, ``ood_hold``) or the model is too uncertain
   (``width > max_width``, ``uncertainty_hold``), the candidate becomes the last safe target; the
   limits below then bring the limb to rest smoothly (a slow fallback, not a jump);
2. **workspace** - clamp to ``[lower, upper]`` (the environment's and the training workspace);
3. **velocity** - the velocity the candidate asks for, ``(candidate - last) / dt``, is limited:
   norm of the position components (the first ``position_dims``) to ``max_speed``, each further
   (angle) component to ``max_angular_speed``;
4. **acceleration** - its change from the last commanded velocity likewise, to ``max_accel * dt``
   and ``max_angular_accel * dt``. The result stays within the velocity limits (it lies between
   two velocities that do), so a step far away ramps up at ``max_accel`` to ``max_speed``.

A kind counts as an intervention on a step when it changed the command. A candidate inside every
limit passes through bit for bit. The distance and width scores come from
:mod:`torch_it2pf.assist.monitor`; their thresholds are the training data's largest values times
``ood_factor`` / ``uncertainty_factor`` (:func:`torch_it2pf.assist.monitor.calibrate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["INTERVENTIONS", "SafetyConfig", "SafetyLayer"]

INTERVENTIONS = (
    "nonfinite_hold",
    "ood_hold",
    "uncertainty_hold",
    "workspace",
    "velocity",
    "acceleration",
)


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety layer, checked on construction.

    Defaults: the follower commands recorded in the four shipped datasets reach at most 0.54 m/s
    and 47 m/s^2 (position; 100 Hz differences, tremor and sensor noise included), and 8.1 rad/s
    and 775 rad/s^2 (tool angles); the limits sit above what the human second limb did, so they
    catch model glitches and jumps, not ordinary motion.

    Attributes:
        max_speed: limit on the position velocity norm (m/s).
        max_accel: limit on the position acceleration norm (m/s^2).
        max_angular_speed: per-component limit on the angle components (rad/s).
        max_angular_accel: per-component limit on their acceleration (rad/s^2).
        workspace_margin: the training workspace is the training targets' range widened by this
            fraction of the range on both sides (then intersected with the environment's).
        ood_factor: hold when the input distance exceeds this times its training maximum.
        uncertainty_factor: hold when the interval width exceeds this times its training maximum.
        position_dims: how many leading target components are a position (m).
    """

    max_speed: float = 1.0
    max_accel: float = 60.0
    max_angular_speed: float = 12.0
    max_angular_accel: float = 1000.0
    workspace_margin: float = 0.1
    ood_factor: float = 1.5
    uncertainty_factor: float = 2.0
    position_dims: int = 3

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_accel", "max_angular_speed", "max_angular_accel"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not (0.0 <= self.workspace_margin < math.inf):
            raise ValueError(f"workspace_margin must be >= 0, got {self.workspace_margin!r}")
        for name in ("ood_factor", "uncertainty_factor"):
            if not getattr(self, name) >= 1.0:
                raise ValueError(
                    f"{name} must be >= 1 (a threshold below the training "
                    f"maximum would hold on training data), got "
                    f"{getattr(self, name)!r}"
                )
        if not (isinstance(self.position_dims, int) and self.position_dims >= 0):
            raise ValueError(
                f"position_dims must be a non-negative int, got {self.position_dims!r}"
            )


def _limit(vec: np.ndarray, split: int, norm_limit: float, each_limit: float) -> np.ndarray:
    """``vec`` with its first ``split`` entries norm-limited and the rest clipped entrywise."""
    out = vec.copy()
    norm = float(np.linalg.norm(out[:split]))
    if norm > norm_limit:
        out[:split] *= norm_limit / norm
    out[split:] = np.clip(out[split:], -each_limit, each_limit)
    return out


class SafetyLayer:
    """Stateful safety filter of one assisted limb's target (see the module docstring).

    Args:
        config: thresholds.
        lower, upper: ``(d,)`` workspace bounds of the target, ``lower <= upper``.
        dt: control period (s).
        max_distance: out-of-distribution threshold on the input distance (``inf``: off).
        max_width: uncertainty threshold on the interval width (``inf``: off).

    Attributes:
        counts: intervention kind -> number of steps it changed the command since :meth:`reset`.
        active: the kinds that acted on the last step.
    """

    def __init__(
        self,
        config: SafetyConfig,
        lower: np.ndarray,
        upper: np.ndarray,
        dt: float,
        max_distance: float = math.inf,
        max_width: float = math.inf,
    ) -> None:
        self.config = config
        self.lower = np.asarray(lower, dtype=np.float64).copy()
        self.upper = np.asarray(upper, dtype=np.float64).copy()
        if self.lower.ndim != 1 or self.lower.shape != self.upper.shape:
            raise ValueError(
                f"lower and upper must be 1-D of one shape, got {self.lower.shape} "
                f"and {self.upper.shape}"
            )
        if np.isnan(self.lower).any() or np.isnan(self.upper).any():
            raise ValueError("workspace bounds contain NaN")
        if np.any(self.lower > self.upper):
            raise ValueError(
                f"workspace lower bound exceeds upper bound at components "
                f"{np.flatnonzero(self.lower > self.upper).tolist()}"
            )
        if config.position_dims > self.lower.shape[0]:
            raise ValueError(
                f"position_dims = {config.position_dims} exceeds the target size "
                f"{self.lower.shape[0]}"
            )
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be positive and finite, got {dt}")
        for name, value in (("max_distance", max_distance), ("max_width", max_width)):
            if not value > 0:
                raise ValueError(f"{name} must be > 0 (inf disables it), got {value}")
        self.dt = float(dt)
        self.max_distance, self.max_width = float(max_distance), float(max_width)
        self.counts = dict.fromkeys(INTERVENTIONS, 0)
        self.active: tuple[str, ...] = ()
        self._last: np.ndarray | None = None
        self._velocity = np.zeros_like(self.lower)

    def reset(self, target: np.ndarray) -> None:
        """Start an episode at rest at ``target`` ``(d,)`` (the limb's pose); zero the counts."""
        target = np.asarray(target, dtype=np.float64)
        if target.shape != self.lower.shape or not np.all(np.isfinite(target)):
            raise ValueError(
                f"reset target must be finite with shape {self.lower.shape}, got {target.shape}"
            )
        self._last = np.clip(target, self.lower, self.upper)
        self._velocity = np.zeros_like(self.lower)
        self.counts = dict.fromkeys(INTERVENTIONS, 0)
        self.active = ()

    def __call__(
        self, target: np.ndarray, distance: float = math.nan, width: float = math.nan
    ) -> np.ndarray:
        """The safe command for candidate ``target`` ``(d,)``.

        Args:
            target: the model's target (may be non-finite: then the layer holds).
            distance: input distance score of this step; NaN = not available.
            width: interval width score of this step; NaN = not available.

        Returns:
            The commanded target ``(d,)``.
        """
        if self._last is None:
            raise RuntimeError("call reset(target) before the first step")
        cfg, last = self.config, self._last
        target = np.asarray(target, dtype=np.float64)
        if target.shape != last.shape:
            raise ValueError(f"target must have shape {last.shape}, got {target.shape}")
        active = []
        if not np.all(np.isfinite(target)):
            active.append("nonfinite_hold")
        elif distance > self.max_distance:
            active.append("ood_hold")
        elif width > self.max_width:
            active.append("uncertainty_hold")
        cand = last.copy() if active else target
        clamped = np.clip(cand, self.lower, self.upper)
        if not np.array_equal(clamped, cand):
            active.append("workspace")
        split = cfg.position_dims
        wanted = (clamped - last) / self.dt
        capped = _limit(wanted, split, cfg.max_speed, cfg.max_angular_speed)
        if not np.array_equal(capped, wanted):
            active.append("velocity")
        change = _limit(
            capped - self._velocity, split, cfg.max_accel * self.dt, cfg.max_angular_accel * self.dt
        )
        if not np.array_equal(change, capped - self._velocity):
            active.append("acceleration")
        limited = self._velocity + change
        dynamic = {"acceleration", "velocity"} & set(active)
        command = np.clip(last + limited * self.dt, self.lower, self.upper) if dynamic else clamped
        self._velocity = (command - last) / self.dt
        self._last = command
        self.active = tuple(active)
        for kind in active:
            self.counts[kind] += 1
        return command.copy()
