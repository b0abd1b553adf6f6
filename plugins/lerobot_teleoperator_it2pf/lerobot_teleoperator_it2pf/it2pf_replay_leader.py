"""The ``it2pf_replay_leader`` teleoperator: a leader arm played back from a LeRobot dataset.

A scripted stand-in for a leader device, for rehearsing assistance in the sim and for tests:
``get_action`` returns the next frame of one episode's joint columns (after the last frame it
keeps returning the last one).
"""

from __future__ import annotations

import numpy as np
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.errors import DeviceNotConnectedError

from lerobot_teleoperator_it2pf.config_it2pf_replay_leader import It2pfReplayLeaderConfig

__all__ = ["It2pfReplayLeader"]


class It2pfReplayLeader(Teleoperator):
    """Replays ``config.joints`` of ``config.episode`` (see the module docstring)."""

    config_class = It2pfReplayLeaderConfig
    name = "it2pf_replay_leader"

    def __init__(self, config: It2pfReplayLeaderConfig) -> None:
        from torch_it2pf.data.selection import resolve_selection
        from torch_it2pf.data.source import LeRobotSource

        super().__init__(config)
        self.config = config
        selections = resolve_selection(config.joints, LeRobotSource(config.dataset).features)
        self._keys = [n.removeprefix(config.strip_prefix) for s in selections for n in s.names]
        self._frames: np.ndarray | None = None
        self.frame = 0

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self._keys, float)

    @property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._frames is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, calibrate: bool = True) -> None:
        """Read the episode's joint columns; the replay starts at its first frame."""
        from torch_it2pf.assist.data import load_columns

        (self._frames,) = load_columns(
            self.config.dataset, self.config.joints, [self.config.episode]
        )
        self.frame = 0

    def calibrate(self) -> None:
        """A recording has no calibration."""

    def configure(self) -> None:
        """A recording has nothing to configure."""

    def get_action(self) -> dict[str, float]:
        """The current frame's joints; advances to the next frame."""
        if self._frames is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        row = self._frames[min(self.frame, len(self._frames) - 1)]
        self.frame += 1
        return dict(zip(self._keys, row.tolist(), strict=True))

    def send_feedback(self, feedback: dict[str, float]) -> None:
        """A recording takes no feedback.

        Raises:
            ValueError: if ``feedback`` is not empty.
        """
        if feedback:
            raise ValueError(f"{self.name} takes no feedback, got keys {sorted(feedback)}")

    def disconnect(self) -> None:
        """Forget the frames."""
        self._frames = None
