"""The three hand-foot tasks of paper section III-A: soft ball, rigid block, conveyor block.

Both arms carry flat plates; an object counts as *released* when neither plate touches it and as
*resting* when it is also slow and upright. Success (checked on every frame):

* ball: the ball rests inside the basin (centre over the basin floor, below the rim), released;
* block: the block has rested in the left area, and now rests back in the right (start) area;
* conveyor: the block rests in the red target area on the table.
"""

from __future__ import annotations

import mujoco
import numpy as np

from torch_it2pf.sim.tasks.base import Task, body_geoms, in_box, touching, upright

__all__ = ["BallTask", "BlockTask", "ConveyorTask", "HandFootTask"]

_HALF_BLOCK = np.array([0.08, 0.06, 0.07])  # 16 x 12 x 14 cm (x, y, z)


class HandFootTask(Task):
    """Common part: plate contacts, workspace of both arms (plate position, m)."""

    workspace = {
        "leader": (np.array([0.3, -0.35, 0.03]), np.array([0.8, 0.3, 0.45])),
        "follower": (np.array([0.3, -0.3, 0.03]), np.array([0.8, 0.35, 0.45])),
    }

    def __init__(self, model: mujoco.MjModel) -> None:
        super().__init__(model)
        self.plates = body_geoms(model, "", ("left_plate", "right_plate"))
        self.object_geoms = frozenset(
            g for g in range(model.ngeom) if model.geom_bodyid[g] == self.object_body
        )

    def released(self, data: mujoco.MjData) -> bool:
        """No plate touches the object."""
        return not touching(data, self.plates, self.object_geoms)

    def resting(self, data: mujoco.MjData, max_speed: float = 0.05) -> bool:
        """Object released, slow and upright."""
        speed = np.linalg.norm(self.object_velocity(data)[:3])
        pose = self.object_pose(data)
        return speed < max_speed and upright(pose[3:], 0.3) and self.released(data)

    def home(self) -> tuple[np.ndarray, np.ndarray]:
        centre = np.array([0.5, self.layout()["start"][1], 0.3])
        return centre - [0.0, 0.14, 0.0], centre + [0.0, 0.14, 0.0]


class BallTask(HandFootTask):
    """Pick the soft ball from its pedestal and drop it into the basin.

    Per episode the pedestal (with the ball) and the basin move by up to +-3 cm in x and +-2 cm
    in y.
    """

    name = "ball"
    goal = "basin"

    def __init__(self, model: mujoco.MjModel) -> None:
        super().__init__(model)
        self._pedestal, self._basin = model.body("pedestal").id, model.body("basin").id
        self._nominal = model.body_pos[[self._pedestal, self._basin]].copy()
        self._rest = model.body_pos[self.object_body] - self._nominal[0]

    def reset(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        shift = rng.uniform([-0.03, -0.02, 0.0], [0.03, 0.02, 0.0], size=(2, 3))
        self.model.body_pos[[self._pedestal, self._basin]] = self._nominal + shift
        self.set_object(data, self.model.body_pos[self._pedestal] + self._rest)

    def layout(self) -> dict[str, np.ndarray]:
        return {
            "start": self.model.body_pos[self._pedestal] + self._rest,
            "basin": self.model.body_pos[self._basin].copy(),
        }

    def success(self, data: mujoco.MjData) -> bool:
        pos = self.object_pose(data)[:3]
        inside = in_box(pos[:2], self.model.body_pos[self._basin][:2], [0.1, 0.1])
        return inside and pos[2] < 0.1 and self.released(data)


class BlockTask(HandFootTask):
    """Move the block from the right area to the left area and back.

    Per episode both areas move by up to +-2 cm in x and +-1.5 cm in y; the block starts within
    +-1 cm of the right area's centre, turned by up to +-0.05 rad.
    """

    name = "block"
    goal = "area_left"

    def __init__(self, model: mujoco.MjModel) -> None:
        super().__init__(model)
        self._areas = [model.geom("area_right").id, model.geom("area_left").id]
        self._nominal = model.geom_pos[self._areas].copy()
        self.visited_left = False

    def reset(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        shift = rng.uniform([-0.02, -0.015, 0.0], [0.02, 0.015, 0.0], size=(2, 3))
        self.model.geom_pos[self._areas] = self._nominal + shift
        start = self.model.geom_pos[self._areas[0]] * [1, 1, 0] + [0, 0, _HALF_BLOCK[2]]
        start += rng.uniform([-0.01, -0.01, 0], [0.01, 0.01, 0])
        self.set_object(data, start, rng.uniform(-0.05, 0.05))
        self.visited_left = False

    def layout(self) -> dict[str, np.ndarray]:
        right, left = (self.model.geom_pos[a] * [1, 1, 0] for a in self._areas)
        return {"start": right + [0, 0, _HALF_BLOCK[2]], "area_right": right, "area_left": left}

    def _rests_in(self, data: mujoco.MjData, area: int) -> bool:
        pos = self.object_pose(data)[:3]
        inside = in_box(pos[:2], self.model.geom_pos[area][:2], [0.06, 0.05])
        return inside and pos[2] < _HALF_BLOCK[2] + 0.01 and self.resting(data)

    def update(self, data: mujoco.MjData) -> None:
        if not self.visited_left and self._rests_in(data, self._areas[1]):
            self.visited_left = True

    def success(self, data: mujoco.MjData) -> bool:
        return self.visited_left and self._rests_in(data, self._areas[0])


class ConveyorTask(HandFootTask):
    """Catch the block riding the conveyor belt and put it in the target area.

    Per episode the block starts at x in [0.92, 1.0] m, within +-1 cm of the belt's centre line,
    turned by up to +-0.05 rad; the belt runs towards the arms at 4-6 cm/s; the target area
    moves by up to +-2 cm.
    """

    name = "conveyor"
    goal = "target_area"

    def __init__(self, model: mujoco.MjModel) -> None:
        super().__init__(model)
        self._area = model.body("target_area").id
        self._nominal = model.body_pos[self._area].copy()
        self._belt_act = model.actuator("belt").id
        self._belt_qpos = int(model.jnt_qposadr[model.joint("belt").id])
        self._belt_top = float(model.body_pos[model.body("belt").id][2] + 0.005)
        self.belt_speed = 0.05
        self._start = model.body_pos[self.object_body].copy()

    def reset(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        self.model.body_pos[self._area] = self._nominal + rng.uniform(
            [-0.02, -0.02, 0], [0.02, 0.02, 0]
        )
        self.belt_speed = float(rng.uniform(0.04, 0.06))
        data.qpos[self._belt_qpos] = 0.0
        self._start = np.array(
            [rng.uniform(0.92, 1.0), rng.uniform(-0.01, 0.01), self._belt_top + _HALF_BLOCK[2]]
        )
        self.set_object(data, self._start, rng.uniform(-0.05, 0.05))

    def layout(self) -> dict[str, np.ndarray]:
        return {
            "start": self._start.copy(),
            "target_area": self.model.body_pos[self._area].copy(),
            "rest_height": np.array([_HALF_BLOCK[2]]),
        }

    def control(self, data: mujoco.MjData) -> None:
        data.ctrl[self._belt_act] = -self.belt_speed

    def success(self, data: mujoco.MjData) -> bool:
        pos = self.object_pose(data)[:3]
        inside = in_box(pos[:2], self.model.body_pos[self._area][:2], [0.06, 0.05])
        return inside and pos[2] < _HALF_BLOCK[2] + 0.01 and self.resting(data)
