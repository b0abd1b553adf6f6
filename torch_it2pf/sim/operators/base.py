"""Scripted human-like operator: a task plan of phases played with minimum-jerk movements.

A :class:`Plan` is a sequence of :class:`Phase` objects, each giving the end value of both
limbs' intended targets: a fixed array, ``None`` (stay), or a function ``f(obs, start)`` of the
observation and of the limb's intended target when the phase began (e.g. "the ring's wall", or
"the same place with the jaws open"). Each
limb moves from the value it had when the phase began to the phase's end value along a
minimum-jerk profile of the phase's duration, on its own clock delayed by the limb's lag; a phase
with ``until`` lasts until the condition holds (reaction to the object). The commanded target is
the intended one plus physiological tremor and white sensor noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from torch_it2pf.sim.operators.motion import LimbNoise, Tremor, min_jerk

__all__ = ["Obs", "Phase", "Plan", "PlanOperator", "Value"]

Obs = dict[str, np.ndarray]
Value = np.ndarray | Callable[[Obs, np.ndarray], np.ndarray] | None


@dataclass(frozen=True)
class Phase:
    """One step of a task script.

    Attributes:
        duration: movement time (s), > 0.
        leader, follower: end values of the limbs' targets; a callable ``f(obs, start)`` is
            evaluated once when the limb enters the phase, or at every step if ``track``.
        track: re-evaluate callables at every step (pursuit of a moving object).
        until: if given, the phase also lasts until ``until(obs)`` holds (at most ``timeout`` s).
        timeout: upper bound of a phase with ``until`` (s).
        sync: both limbs start the phase together (no per-limb delay), e.g. while they hold
            an object between them.
    """

    duration: float
    leader: Value = None
    follower: Value = None
    track: bool = False
    until: Callable[[Obs], bool] | None = None
    timeout: float = 30.0
    sync: bool = False

    def __post_init__(self) -> None:
        if not self.duration > 0:
            raise ValueError(f"phase duration must be positive, got {self.duration}")


@dataclass(frozen=True)
class Plan:
    """A task script: phases, per-limb maximum onset delay (s) and noise (leader, follower).

    Each limb starts each non-``sync`` phase late by a delay drawn in ``[0, lag]``.
    """

    phases: tuple[Phase, ...]
    lags: tuple[float, float]
    noise: tuple[LimbNoise, LimbNoise]


class _LimbTrack:
    """One limb's intended target along the plan; phase ``i`` starts ``delays[i]`` late."""

    def __init__(self, role: str, start: np.ndarray, delays: np.ndarray) -> None:
        self.role, self.delays = role, delays
        self.k, self.t0 = -1, 0.0
        self.start, self.end = start.copy(), start.copy()

    def _end_value(self, phase: Phase, obs: Obs) -> np.ndarray:
        value = getattr(phase, self.role)
        if value is None:
            return self.start.copy()
        return np.asarray(value(obs, self.start) if callable(value) else value, dtype=np.float64)

    def _blend(self, t: float, phases: tuple[Phase, ...]) -> np.ndarray:
        if self.k < 0:
            return self.start.copy()
        s = min_jerk((t - self.t0) / phases[self.k].duration)
        return self.start + s * (self.end - self.start)

    def __call__(
        self, t: float, phases: tuple[Phase, ...], bounds: list[float], obs: Obs
    ) -> np.ndarray:
        while self.k + 1 < min(len(bounds), len(phases)) and (
            t >= bounds[self.k + 1] + self.delays[self.k + 1] - 1e-9
        ):
            self.start = self._blend(t, phases)
            self.k += 1
            self.t0 = bounds[self.k] + self.delays[self.k]
            self.end = self._end_value(phases[self.k], obs)
        if self.k >= 0 and phases[self.k].track:
            self.end = self._end_value(phases[self.k], obs)
        return self._blend(t, phases)


class PlanOperator:
    """Plays a :class:`Plan` at a fixed control period.

    Args:
        plan: the script.
        start: ``(leader, follower)`` targets at time 0 (the limbs' poses at reset).
        rng: generator of tremor parameters and sensor noise.
        dt: control period (s); the k-th call is at time ``k * dt``.
    """

    def __init__(
        self, plan: Plan, start: tuple[np.ndarray, np.ndarray], rng: np.random.Generator, dt: float
    ) -> None:
        self.plan, self.rng, self.dt = plan, rng, dt
        n = len(plan.phases)
        free = np.array([not p.sync for p in plan.phases], dtype=np.float64)
        self._delays = [rng.uniform(0.0, lag, size=n) * free for lag in plan.lags]
        self._tracks = [
            _LimbTrack(r, np.asarray(s, dtype=np.float64), d)
            for r, s, d in zip(("leader", "follower"), start, self._delays, strict=True)
        ]
        self._tremor = [Tremor(rng, n.tremor) for n in plan.noise]
        self._bounds = [0.0]
        self._step = 0

    @property
    def time(self) -> float:
        """Time of the next command (s)."""
        return self._step * self.dt

    @property
    def done(self) -> bool:
        """All phases are over for both limbs."""
        phases = self.plan.phases
        lag = max(d[-1] for d in self._delays)
        return len(self._bounds) > len(phases) and self.time >= self._bounds[-1] + lag

    def _advance(self, t: float, obs: Obs) -> None:
        phases = self.plan.phases
        while len(self._bounds) <= len(phases):
            phase, begin = phases[len(self._bounds) - 1], self._bounds[-1]
            end = begin + phase.duration
            if t < end - 1e-9:
                return
            if phase.until is not None and not phase.until(obs) and t - begin < phase.timeout:
                return
            self._bounds.append(end if phase.until is None else max(end, t))

    def intended(self, obs: Obs) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free targets at the current time, advancing the phase clock."""
        t = self.time
        self._advance(t, obs)
        leader, follower = (tr(t, self.plan.phases, self._bounds, obs) for tr in self._tracks)
        return leader, follower

    def __call__(self, obs: Obs) -> tuple[np.ndarray, np.ndarray]:
        """Commanded ``(leader_target, follower_target)`` for this control step."""
        intended = self.intended(obs)
        t = self.time
        out = tuple(
            x + trem(t) + self.rng.normal(0.0, 1.0, x.shape) * noise.sensor
            for x, trem, noise in zip(intended, self._tremor, self.plan.noise, strict=True)
        )
        self._step += 1
        return out
