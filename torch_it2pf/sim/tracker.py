"""Tracked poses for the closed loop, as a camera or motion-capture system would give them.

The assistant never reads the simulator's object or goal state directly: a :class:`PoseTracker`
turns the true poses of each observation (``object_pose``, ``goal_pose``, ``(7,)`` position and
quaternion) into readings that are

* **late** by ``latency`` (rounded to whole control periods): the reading at step ``t`` is the
  pose of step ``t - L``; before ``L`` steps have passed there is none;
* **noisy**: white Gaussian noise of standard deviation ``noise`` (m) on each position axis (the
  quaternion is kept);
* **missing** with probability ``dropout`` per step (a lost frame: every pose of that step).

A missing reading is ``None``; the assistant holds through it (the safety layer's non-finite
hold), it never raises. Seeded, so a closed-loop run is reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from torch_it2pf.sim.env import CONTROL_DT

__all__ = ["TRACKED", "PoseTracker", "TrackerConfig"]

TRACKED = ("object_pose", "goal_pose")


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker imperfections (all 0: the true poses, at once).

    Attributes:
        noise: position noise standard deviation per axis (m), >= 0.
        latency: delay of every reading (s), >= 0.
        dropout: probability that a step's reading is missing, in ``[0, 1)``.
    """

    noise: float = 0.0
    latency: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        for name in ("noise", "latency"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"tracker {name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.dropout, int | float) and 0.0 <= self.dropout < 1.0):
            raise ValueError(f"tracker dropout must be in [0, 1), got {self.dropout!r}")


class PoseTracker:
    """Delayed, noisy, lossy readings of the tracked poses (see the module docstring).

    Args:
        config: the imperfections.
        seed: seed of the noise and dropout generator (re-applied by :meth:`reset`).
        dt: control period (s).
    """

    def __init__(
        self, config: TrackerConfig | None = None, seed: int = 0, dt: float = CONTROL_DT
    ) -> None:
        self.config = TrackerConfig() if config is None else config
        self.seed, self.dt = int(seed), float(dt)
        self.lag = round(self.config.latency / self.dt)
        self.reset()

    def reset(self) -> None:
        """Start an episode: forget every pose seen, restart the generator."""
        self._rng = np.random.default_rng(self.seed)
        self._seen: deque[dict[str, np.ndarray]] = deque(maxlen=self.lag + 1)

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
        """This step's readings ``{name: (7,)}`` of :data:`TRACKED` poses in ``obs``, or None
        when the reading is missing (dropout, or nothing has arrived yet)."""
        self._seen.append(
            {k: np.asarray(obs[k], dtype=np.float64).copy() for k in TRACKED if k in obs}
        )
        lost = self.config.dropout > 0 and self._rng.random() < self.config.dropout
        if lost or len(self._seen) <= self.lag:
            return None
        out = {}
        for name, pose in self._seen[0].items():
            pose = pose.copy()
            if self.config.noise > 0:
                pose[:3] += self._rng.normal(0.0, self.config.noise, 3)
            out[name] = pose
        return out
