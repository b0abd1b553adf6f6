"""The ``it2pf_sim`` robot: a torch-it2pf MuJoCo scene behind LeRobot's ``Robot`` interface.

Its action and observation keys are the scene's joint names, leader arm then follower arm
(``leader_joint1`` ... ``follower_joint7`` for the arm scenes, the tools' joints and jaws for
peg transfer), so the state LeRobot records is named like the toolkit's own datasets
(``datasets/hand_foot_*``). ``send_action`` commands the joints (position actuators) and advances
one control period of 10 ms; cameras render offscreen, also without a display. Use 100 fps.
"""

from __future__ import annotations

import numpy as np
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceNotConnectedError

from lerobot_robot_it2pf_sim.config_it2pf_sim import It2pfSimConfig

__all__ = ["It2pfSim"]


class It2pfSim(Robot):
    """A scene of ``config.task`` (see the module docstring).

    Attributes:
        env: the :class:`torch_it2pf.sim.TeleopEnv`.
        cameras: the rendered camera names (LeRobot counts them for its image writers).
    """

    config_class = It2pfSimConfig
    name = "it2pf_sim"

    def __init__(self, config: It2pfSimConfig) -> None:
        from torch_it2pf.sim import make_env

        super().__init__(config)
        self.config = config
        self.env = make_env(config.task, config.seed)
        known = [self.env.model.camera(i).name for i in range(self.env.model.ncam)]
        unknown = [c for c in config.camera_names if c not in known]
        if unknown:
            raise ValueError(
                f"scene {config.task!r} has no camera {unknown}; its cameras: {', '.join(known)}"
            )
        self.cameras = tuple(config.camera_names)
        if not config.shadows:
            self.env.model.vis.quality.shadowsize = 0
            self.env.model.vis.quality.offsamples = 0
        self._connected = False

    @property
    def _joints(self) -> tuple[str, ...]:
        return self.env.state_names

    @property
    def observation_features(self) -> dict:
        shape = (self.config.camera_height, self.config.camera_width, 3)
        return {**dict.fromkeys(self._joints, float), **dict.fromkeys(self.cameras, shape)}

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self._joints, float)

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, calibrate: bool = True) -> None:
        """Reset the scene (placement from ``seed``), both arms at their home posture."""
        self.env.reset(self.config.seed)
        for cam in self.cameras:  # creates the offscreen context before the first tick
            self.env.render(cam, self.config.camera_width, self.config.camera_height)
        self._connected = True

    def calibrate(self) -> None:
        """A simulated arm needs no calibration."""

    def configure(self) -> None:
        """A simulated arm has nothing to configure."""

    def _require(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected")

    def get_observation(self) -> dict:
        """Measured joints ``{name: rad or m}`` and camera images ``(H, W, 3)`` uint8."""
        self._require()
        obs = dict(zip(self._joints, self.env.observation()["joint_pos"].tolist(), strict=True))
        for cam in self.cameras:
            obs[cam] = self.env.render(cam, self.config.camera_width, self.config.camera_height)
        return obs

    def send_action(self, action: dict[str, float]) -> dict[str, float]:
        """Command every joint and advance 10 ms; returns the commands sent (after clipping to
        the actuators' ranges).

        Raises:
            ValueError: if a joint is missing or not finite.
        """
        self._require()
        missing = [j for j in self._joints if j not in action]
        if missing:
            raise ValueError(
                f"action lacks joints {missing}; {self.name} needs {', '.join(self._joints)}"
            )
        self.env.step_joints(np.array([float(action[j]) for j in self._joints]))
        sent = self.env.data.ctrl[
            np.concatenate([self.env.leader.act_ids, self.env.follower.act_ids])
        ]
        return dict(zip(self._joints, sent.tolist(), strict=True))

    def disconnect(self) -> None:
        """Release the offscreen renderer."""
        self.env.close()
        self._connected = False
