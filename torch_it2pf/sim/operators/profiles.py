"""Operator profiles: how one person performs a task differently from another.

A profile changes a task script in two ways. The task planners read its path and placement
fields (approach side, heights, placement ranges, hesitation); :func:`apply_profile` then
scales the finished :class:`~torch_it2pf.sim.operators.base.Plan` (speed, pauses, inter-limb
lag, tremor, sensor noise). Every scale is 1 and every offset 0 in ``nominal``, which
reproduces the unprofiled operator bit for bit: the planners draw the same random numbers in the
same order and multiply them by 1.0.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from torch_it2pf.sim.operators.base import Phase, Plan
from torch_it2pf.sim.operators.motion import LimbNoise

__all__ = ["PROFILES", "OperatorProfile", "apply_profile", "get_profile"]


@dataclass(frozen=True)
class OperatorProfile:
    """One operator's way of doing the tasks (unitless; each task gives the lengths).

    Attributes:
        speed: every movement and hold takes ``1 / speed`` of its nominal time.
        lag: scale of each limb's maximum onset delay (inter-limb timing).
        pause: scale of the phases in which both limbs hold still.
        hesitation: extra hold before grasping and before releasing, drawn in
            ``[0.5, 1] * hesitation`` s and then scaled like every hold (``pause / speed``);
            0: none, and no random number is drawn.
        side: approach side in ``[-1, 1]``: the approach and retreat waypoints move sideways by
            ``side`` times the task's reach (4 cm hand-foot along x, 1 cm peg transfer along y).
        height: scale of the approach, lift, carry and retreat heights (high arcs or flat).
        spread: scale of the placement ranges (drop point, areas, handover point).
        tremor, noise: scales of both limbs' tremor RMS and sensor-noise std.
    """

    speed: float = 1.0
    lag: float = 1.0
    pause: float = 1.0
    hesitation: float = 0.0
    side: float = 0.0
    height: float = 1.0
    spread: float = 1.0
    tremor: float = 1.0
    noise: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value):
                raise ValueError(f"profile field {f.name} must be finite, got {value}")
        for name in ("speed", "pause", "height", "spread"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"profile field {name} must be positive, got {getattr(self, name)}"
                )
        for name in ("lag", "hesitation", "tremor", "noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"profile field {name} must be >= 0, got {getattr(self, name)}")
        if not -1.0 <= self.side <= 1.0:
            raise ValueError(f"profile field side must be in [-1, 1], got {self.side}")

    def hesitate(self, rng: np.random.Generator) -> list[Phase]:
        """The hesitation hold to insert (empty without hesitation)."""
        if self.hesitation == 0:
            return []
        return [Phase(float(rng.uniform(0.5, 1.0)) * self.hesitation)]


#: Named profiles, the same for every task: ``nominal`` (the recorded datasets' operator);
#: ``brisk`` (30 % faster, half the pauses and inter-limb lag, approaches from the +side, flat
#: paths, twice the tremor); ``cautious`` (20 % slower, long pauses and hesitation before each
#: grasp and release, 1.5x the lag, approaches from the -side, high arcs, placements 1.5x as
#: spread, steadier hand).
PROFILES = {
    "nominal": OperatorProfile(),
    "brisk": OperatorProfile(
        speed=1.3, lag=0.5, pause=0.5, side=1.0, height=0.8, tremor=2.0, noise=1.5
    ),
    "cautious": OperatorProfile(
        speed=0.8,
        lag=1.5,
        pause=2.0,
        hesitation=0.5,
        side=-1.0,
        height=1.25,
        spread=1.5,
        tremor=0.6,
    ),
}


def get_profile(profile: str | OperatorProfile) -> OperatorProfile:
    """``profile`` itself, or the entry of :data:`PROFILES` it names."""
    if isinstance(profile, OperatorProfile):
        return profile
    if profile not in PROFILES:
        raise ValueError(f"unknown operator profile {profile!r}; valid: {', '.join(PROFILES)}")
    return PROFILES[profile]


def _is_hold(phase: Phase) -> bool:
    return phase.leader is None and phase.follower is None and phase.until is None


def apply_profile(plan: Plan, profile: OperatorProfile) -> Plan:
    """``plan`` with the profile's speed, pauses, lags, tremor and noise."""
    phases = tuple(
        replace(p, duration=p.duration * (profile.pause if _is_hold(p) else 1.0) / profile.speed)
        for p in plan.phases
    )
    noise = tuple(
        LimbNoise(tremor=n.tremor * profile.tremor, sensor=n.sensor * profile.noise)
        for n in plan.noise
    )
    lead, follow = (lag * profile.lag for lag in plan.lags)
    return Plan(phases, lags=(lead, follow), noise=(noise[0], noise[1]))
