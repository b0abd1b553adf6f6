"""Scripts of the hand-foot tasks: both plates approach the object, squeeze, lift, carry, release.

The two plates move about a shared grasp centre ``c`` with half-separation ``h`` between their
contact faces: the leader (foot, right arm) is at ``c - (0, h, 0)``, the follower (hand, left
arm) at ``c + (0, h, 0)``. Squeezing commands ``h`` 8-18 mm below the object's half width, so the
position servos press the plates into it. Outside the phases in which both plates hold the
object, the foot starts each movement 0-80 ms late and the hand 0-30 ms late; the foot is also
noisier (tremor RMS 1.5 mm vs 0.8 mm per axis, sensor noise 1.0 mm vs 0.3 mm). Per episode the
timing of every phase (x0.85-1.15, times a tempo of x0.9-1.1), approach, lift and carry heights,
squeeze depth and small placement offsets vary. An operator profile moves the approach and
retreat waypoints sideways along x (up to 4 cm), scales the approach, lift, carry and retreat
heights and the placement ranges, and may hesitate before each grasp and release.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from torch_it2pf.sim.operators.base import Obs, Phase, Plan
from torch_it2pf.sim.operators.motion import LimbNoise, phase_timer
from torch_it2pf.sim.operators.profiles import OperatorProfile

__all__ = ["ball_plan", "block_plan", "conveyor_plan"]

_FOOT = LimbNoise(tremor=np.full(3, 0.0015), sensor=np.full(3, 0.001))
_HAND = LimbNoise(tremor=np.full(3, 0.0008), sensor=np.full(3, 0.0003))
_HALF_WIDTH = 0.06  # half size of the ball and of the block along the squeeze axis (m)
_MIN_LENGTH = 10.5  # s; a script ends with a rest that brings it to at least this length
_REACH = 0.04  # sideways shift of the approach and retreat waypoints at |side| = 1 (m)
Centre = np.ndarray | Callable[[Obs, np.ndarray], np.ndarray]


def _shift(c: Centre, d) -> Centre:
    d = np.asarray(d, dtype=np.float64)
    return (lambda obs, start: c(obs, start) + d) if callable(c) else c + d


def _plates(centre: Centre, half: float, track: bool = False, sync: bool = False) -> dict:
    """Phase fields for the grasp centre ``centre`` and half-separation ``half``."""
    off = np.array([0.0, half, 0.0])
    return {
        "leader": _shift(centre, -off),
        "follower": _shift(centre, off),
        "track": track,
        "sync": sync,
    }


def _object(obs: Obs, start: np.ndarray | None = None) -> np.ndarray:
    """Observed object centre (the operator looks at the object)."""
    return obs["object_pose"][:3].copy()


def _pick(c: Centre, rng, dur, depth, profile: OperatorProfile) -> tuple[list[Phase], float, float]:
    """Approach the resting object at ``c`` from above (and the profile's side), descend,
    squeeze, hold.

    Returns:
        The phases, the open and the squeezing half-separations.
    """
    h_open, squeeze = _HALF_WIDTH + rng.uniform(0.05, 0.07), _HALF_WIDTH - rng.uniform(*depth)
    side = profile.side * _REACH
    return (
        [
            Phase(
                dur(1.4),
                **_plates(_shift(c, [side, 0, rng.uniform(0.1, 0.14) * profile.height]), h_open),
            ),
            *profile.hesitate(rng),
            Phase(dur(1.1), **_plates(_shift(c, [0, 0, rng.uniform(-0.005, 0.005)]), h_open)),
            Phase(dur(0.7), **_plates(c, squeeze)),
            Phase(dur(0.3), sync=True),
        ],
        h_open,
        squeeze,
    )


def _place(
    dest: np.ndarray,
    carry_z: float,
    h_open: float,
    squeeze: float,
    rng,
    dur,
    profile: OperatorProfile,
) -> list[Phase]:
    """Lift the held object to ``carry_z``, carry it above ``dest``, lower, release, retreat."""
    return [
        Phase(
            dur(1.0),
            **_plates(lambda o, s: _object(o) * [1, 1, 0] + [0, 0, carry_z], squeeze, sync=True),
        ),
        Phase(dur(1.8), **_plates(np.array([dest[0], dest[1], carry_z]), squeeze, sync=True)),
        Phase(dur(1.1), **_plates(dest, squeeze, sync=True)),
        *profile.hesitate(rng),
        Phase(dur(0.6), **_plates(dest, h_open)),
        Phase(
            dur(0.9),
            **_plates(
                dest + [profile.side * _REACH, 0, rng.uniform(0.08, 0.12) * profile.height],
                h_open,
            ),
        ),
    ]


def _transfer(
    c: Centre, dest: np.ndarray, carry_z: float, rng, dur, depth, profile: OperatorProfile
) -> list[Phase]:
    """Pick the resting object at ``c``, carry it at height ``carry_z`` and put it at ``dest``."""
    phases, h_open, squeeze = _pick(c, rng, dur, depth, profile)
    return phases + _place(dest, carry_z, h_open, squeeze, rng, dur, profile)


def _finish(phases: list[Phase], rng: np.random.Generator) -> Plan:
    total = sum(p.duration for p in phases)
    phases.append(Phase(max(float(rng.uniform(0.5, 1.0)), _MIN_LENGTH - total)))
    return Plan(tuple(phases), lags=(0.08, 0.03), noise=(_FOOT, _HAND))


def ball_plan(
    obs: Obs, layout: dict[str, np.ndarray], rng: np.random.Generator, profile: OperatorProfile
) -> Plan:
    """Squeeze the ball off its pedestal, carry it over the basin and drop it in."""
    dur = phase_timer(rng)
    ball = _object(obs)
    drop = layout["basin"] + [
        rng.uniform(-0.02, 0.02) * profile.spread,
        rng.uniform(-0.02, 0.02) * profile.spread,
        rng.uniform(0.13, 0.15),
    ]
    carry_z = ball[2] + rng.uniform(0.05, 0.08) * profile.height
    phases = [Phase(dur(0.5))] + _transfer(ball, drop, carry_z, rng, dur, (0.012, 0.018), profile)
    return _finish(phases, rng)


def block_plan(
    obs: Obs, layout: dict[str, np.ndarray], rng: np.random.Generator, profile: OperatorProfile
) -> Plan:
    """Block from the right area to the left one, put down, picked again and brought back."""
    dur = phase_timer(rng)
    rest_z = layout["start"][2]
    left = layout["area_left"] + [
        rng.uniform(-0.01, 0.01) * profile.spread,
        rng.uniform(-0.01, 0.01) * profile.spread,
        rest_z + rng.uniform(0.0, 0.004),
    ]
    right = layout["area_right"] + [
        rng.uniform(-0.01, 0.01) * profile.spread,
        rng.uniform(-0.01, 0.01) * profile.spread,
        rest_z + rng.uniform(0.0, 0.004),
    ]
    depth = (0.008, 0.014)
    phases = [Phase(dur(0.5))]
    phases += _transfer(
        _object(obs),
        left,
        rest_z + rng.uniform(0.1, 0.15) * profile.height,
        rng,
        dur,
        depth,
        profile,
    )
    phases.append(Phase(dur(0.4)))
    phases += _transfer(
        _object, right, rest_z + rng.uniform(0.1, 0.15) * profile.height, rng, dur, depth, profile
    )
    return _finish(phases, rng)


def conveyor_plan(
    obs: Obs, layout: dict[str, np.ndarray], rng: np.random.Generator, profile: OperatorProfile
) -> Plan:
    """Wait for the block, pursue it on the belt, squeeze it, lift it off, place it in the area.

    The operator reacts to the object: the pursuit starts when the block passes a trigger line,
    and the plates aim at where the block will be ``lead`` seconds ahead (observed velocity).
    The profile's hesitation delays the pursuit after the trigger and the release.
    """
    dur = phase_timer(rng)
    start = layout["start"]
    h_open, squeeze = _HALF_WIDTH + rng.uniform(0.05, 0.07), _HALF_WIDTH - rng.uniform(0.008, 0.014)
    trigger, lead = rng.uniform(0.78, 0.84), rng.uniform(0.25, 0.4)

    def ahead(seconds: float, dz: float) -> Callable[[Obs, np.ndarray], np.ndarray]:
        v = np.array([1.0, 1.0, 0.0])
        return lambda o, s: _object(o) + o["object_velocity"][:3] * v * seconds + [0, 0, dz]

    hover = np.array(
        [
            rng.uniform(0.6, 0.66) + profile.side * _REACH,
            start[1],
            start[2] + rng.uniform(0.13, 0.17) * profile.height,
        ]
    )
    dest = layout["target_area"] + [
        rng.uniform(-0.01, 0.01) * profile.spread,
        rng.uniform(-0.01, 0.01) * profile.spread,
        layout["rest_height"][0] + rng.uniform(0.0, 0.004),
    ]
    phases = [
        Phase(dur(1.0), **_plates(hover, h_open)),
        Phase(0.2, until=lambda o: o["object_pose"][0] < trigger),
        *profile.hesitate(rng),
        Phase(
            dur(1.2),
            **_plates(ahead(lead, rng.uniform(0.08, 0.11) * profile.height), h_open, track=True),
        ),
        Phase(dur(1.0), **_plates(ahead(0.1, rng.uniform(-0.004, 0.004)), h_open, track=True)),
        Phase(dur(0.6), **_plates(_object, squeeze, track=True)),
        Phase(dur(0.3), **_plates(_object, squeeze, track=True, sync=True)),
    ]
    carry_z = start[2] + rng.uniform(0.08, 0.12) * profile.height
    return _finish(phases + _place(dest, carry_z, h_open, squeeze, rng, dur, profile), rng)
