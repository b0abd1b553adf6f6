"""Script of the peg transfer with handover (paper section IV-A, Fig. 5).

Main tool (leader): above the ring's +x wall with the jaws open, down, close, lift the ring off
the start peg, bring the ring to the handover point. Assistant (follower): meanwhile to a
standby above the handover point, then down onto the ring's -x wall with open jaws, close; the
main tool opens and backs off; the assistant carries the ring over the target peg, lowers it
around the peg, opens and backs off. Targets are ``(x, y, z, roll, theta)``; the jaws pinch
along the roll frame's x axis, so the operator rolls the tool to the ring's yaw. Tremor and
sensor noise are small (motion-scaled surgical teleoperation); the assistant lags by 0-100 ms.
An operator profile moves the main tool's approach waypoint, its retreat and the handover point
sideways along y (up to 1 cm), scales the approach, lift, standby and retreat heights and the
handover point's range, and may hesitate before each grasp and each release.
"""

from __future__ import annotations

import mujoco
import numpy as np

from torch_it2pf.sim.operators.base import Obs, Phase, Plan
from torch_it2pf.sim.operators.motion import LimbNoise, phase_timer
from torch_it2pf.sim.operators.profiles import OperatorProfile

__all__ = ["peg_transfer_plan"]

_MAIN = LimbNoise(
    tremor=np.array([3e-4, 3e-4, 3e-4, 0.005, 0.01]),
    sensor=np.array([1e-4, 1e-4, 1e-4, 0.002, 0.005]),
)
_ASSIST = LimbNoise(
    tremor=np.array([4e-4, 4e-4, 4e-4, 0.006, 0.012]),
    sensor=np.array([1.5e-4, 1.5e-4, 1.5e-4, 0.003, 0.006]),
)
_WALL = 0.0185  # ring centre to wall centre (m)
_RING_TOP = 0.0075  # ring centre to its top face (m)
_SHAFT_COS = 0.77  # cosine of the shafts' tilt from vertical near the board
_REACH = 0.01  # sideways shift of the approach, retreat and handover at |side| = 1 (m)


def _ring_point(obs: Obs, x: float, dz: float) -> np.ndarray:
    """World position of the ring-frame point ``(x, 0, top + dz)``."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, obs["object_pose"][3:])
    return obs["object_pose"][:3] + rot.reshape(3, 3) @ [x, 0.0, _RING_TOP] + [0.0, 0.0, dz]


def _roll(obs: Obs) -> float:
    """Roll that turns the pinch axis onto the ring's x axis (tilted-shaft projection)."""
    w, _, _, c = obs["object_pose"][3:]
    yaw = 2.0 * np.arctan2(c, w)
    return float(np.arctan2(np.sin(yaw), _SHAFT_COS * np.cos(yaw)))


def _at_wall(x: float, dz: float, theta: float, dy: float = 0.0):
    return lambda o, s: np.r_[_ring_point(o, x, dz) + [0.0, dy, 0.0], _roll(o), theta]


def _jaws(theta: float):
    return lambda o, s: np.r_[s[:4], theta]


def _moved(d):
    return lambda o, s: s + np.r_[d, 0.0, 0.0]


def _ring_to(centre: np.ndarray):
    """Move the held ring's centre to ``centre`` (tool keeps its offset to the ring)."""
    return lambda o, s: np.r_[centre + s[:3] - o["object_pose"][:3], s[3:]]


def peg_transfer_plan(
    obs: Obs, layout: dict[str, np.ndarray], rng: np.random.Generator, profile: OperatorProfile
) -> Plan:
    """Main grasps, lifts, hands over; assistant takes the ring to the target peg."""
    dur = phase_timer(rng)
    side, height = profile.side * _REACH, profile.height
    open_main, open_assist = rng.uniform(0.85, 0.95, size=2)
    squeeze_main, squeeze_assist = rng.uniform(-0.35, -0.25, size=2)
    handover = np.array(
        [
            0.5 + rng.uniform(-0.015, 0.015) * profile.spread,
            rng.uniform(-0.01, 0.01) * profile.spread + side,
            rng.uniform(0.075, 0.09),
        ]
    )
    standby = handover + [-_WALL, 0.0, _RING_TOP + rng.uniform(0.025, 0.035) * height]
    above_target = layout["target_peg"] + [0.0, 0.0, rng.uniform(0.06, 0.07)]
    on_target = layout["target_peg"] + [0.0, 0.0, _RING_TOP + rng.uniform(0.001, 0.003)]
    main_home = obs["leader_pose"].copy()
    grip = rng.uniform(-0.0035, -0.0025, size=2)  # mid-jaw 3 mm below the ring top
    phases = [
        Phase(dur(0.6)),
        Phase(
            dur(1.5), leader=_at_wall(_WALL, rng.uniform(0.025, 0.035) * height, open_main, side)
        ),
        *profile.hesitate(rng),
        Phase(dur(1.0), leader=_at_wall(_WALL, grip[0], open_main)),
        Phase(dur(0.6), leader=_jaws(squeeze_main)),
        Phase(dur(0.3)),
        Phase(dur(1.0), leader=_moved([0.0, 0.0, rng.uniform(0.055, 0.065) * height])),
        Phase(
            dur(1.8),
            leader=_ring_to(handover),
            follower=lambda o, s: np.r_[standby, _roll(o), open_assist],
        ),
        Phase(dur(0.4)),
        *profile.hesitate(rng),
        Phase(dur(1.0), follower=_at_wall(-_WALL, grip[1], open_assist)),
        Phase(dur(0.6), follower=_jaws(squeeze_assist)),
        Phase(dur(0.4)),
        Phase(dur(0.5), leader=_jaws(open_main)),
        Phase(dur(0.3)),
        Phase(dur(1.0), leader=_moved([0.0, 0.02 + side, 0.04 * height])),
        Phase(dur(1.8), leader=main_home, follower=_ring_to(above_target)),
        Phase(dur(1.2), follower=_ring_to(on_target)),
        *profile.hesitate(rng),
        Phase(dur(0.5), follower=_jaws(open_assist)),
        Phase(dur(0.3)),
        Phase(dur(1.0), follower=_moved([0.0, -0.02, 0.04])),
    ]
    total = sum(p.duration for p in phases)
    phases.append(Phase(max(float(rng.uniform(0.5, 1.0)), 10.5 - total)))
    return Plan(tuple(phases), lags=(0.0, float(rng.uniform(0.0, 0.1))), noise=(_MAIN, _ASSIST))
