"""Peg transfer with handover (paper section IV-A), FLS-style.

The ring starts on one of the three left pegs and must end on the target peg, one of the three
right pegs (drawn red). Success: the ring is around the target peg (centre within 13.5 mm of its
axis, below its top), resting on the board and touched by neither tool's jaws.
"""

from __future__ import annotations

import mujoco
import numpy as np

from torch_it2pf.sim.tasks.base import Task, body_geoms, touching

__all__ = ["PegTransferTask"]

_RED = np.array([0.9, 0.15, 0.12, 1.0])
_RING_HALF_HEIGHT = 0.0075
_PEG_TOP = 0.035


class PegTransferTask(Task):
    """Leader = main tool (left), follower = assistant tool (right).

    Targets and poses are ``(x, y, z, roll, theta)``: jaw-centre position (m), jaw roll (rad),
    jaw opening angle (rad). Per episode the start peg (one of the three left pegs) and the
    target peg (one of the three right pegs) are drawn, and the ring is turned by up to
    +-0.15 rad.
    """

    name = "peg_transfer"
    goal = "target_peg"
    workspace = {
        "leader": (
            np.array([0.38, -0.12, 0.004, -1.0, -0.5]),
            np.array([0.62, 0.16, 0.15, 1.0, 1.8]),
        ),
        "follower": (
            np.array([0.38, -0.16, 0.004, -1.0, -0.5]),
            np.array([0.62, 0.12, 0.15, 1.0, 1.8]),
        ),
    }

    def __init__(self, model: mujoco.MjModel) -> None:
        super().__init__(model)
        self._left = [model.geom(f"peg_l{i}").id for i in range(3)]
        self._right = [model.geom(f"peg_r{i}").id for i in range(3)]
        self._peg_rgba = model.geom_rgba[self._right[0]].copy()
        self.jaws = body_geoms(
            model, "", ("left_jaw_a", "left_jaw_b", "right_jaw_a", "right_jaw_b")
        )
        self.ring = frozenset(
            g for g in range(model.ngeom) if model.geom_bodyid[g] == self.object_body
        )
        self.start_peg, self.target_peg = self._left[0], self._right[0]

    def peg_position(self, geom: int) -> np.ndarray:
        """Peg axis position on the board, shape ``(3,)`` (z = 0)."""
        return self.model.geom_pos[geom] * [1.0, 1.0, 0.0]

    def reset(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        self.start_peg = self._left[int(rng.integers(3))]
        self.target_peg = self._right[int(rng.integers(3))]
        for g in self._right:
            self.model.geom_rgba[g] = _RED if g == self.target_peg else self._peg_rgba
        start = self.peg_position(self.start_peg) + [0.0, 0.0, _RING_HALF_HEIGHT]
        self.set_object(data, start, rng.uniform(-0.15, 0.15))

    def layout(self) -> dict[str, np.ndarray]:
        return {
            "start": self.peg_position(self.start_peg) + [0.0, 0.0, _RING_HALF_HEIGHT],
            "start_peg": self.peg_position(self.start_peg),
            "target_peg": self.peg_position(self.target_peg),
            "peg_top": np.array([_PEG_TOP]),
        }

    def home(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([0.5, 0.1, 0.09, 0.0, 0.3]), np.array([0.5, -0.1, 0.09, 0.0, 0.3]))

    def success(self, data: mujoco.MjData) -> bool:
        pos = self.object_pose(data)[:3]
        off_axis = np.linalg.norm(pos[:2] - self.model.geom_pos[self.target_peg][:2])
        slow = np.linalg.norm(self.object_velocity(data)[:3]) < 0.02
        return (
            off_axis < 0.0135
            and pos[2] < _PEG_TOP
            and slow
            and not touching(data, self.jaws, self.ring)
        )
