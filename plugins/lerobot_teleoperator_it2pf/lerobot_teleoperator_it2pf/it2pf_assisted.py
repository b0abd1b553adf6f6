"""The ``it2pf_assisted`` teleoperator: a LeRobot leader arm plus a model-driven second arm.

``get_action`` reads the wrapped leader and returns the follower robot's whole bimanual action
(:class:`torch_it2pf.assist.bimanual.BimanualAssist`): the leader's joints as read under
``leader_prefix``, the assisted arm's joints under ``assisted_prefix`` from the model's streamed
prediction, behind the safety layer, through position IK when the model predicts an end-effector
position. ``lerobot-teleoperate`` and ``lerobot-record`` use it unchanged.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot.utils.errors import DeviceNotConnectedError

from lerobot_teleoperator_it2pf.config_it2pf_assisted import It2pfAssistedConfig

__all__ = ["It2pfAssisted", "load_predictor"]

logger = logging.getLogger(__name__)


def load_predictor(path: str | Path):
    """A :class:`~torch_it2pf.assist.StreamingPredictor` of a checkpoint directory or a file
    it2pf-export wrote (TorchScript, or a GP-IT2PFL step as a program or AOTInductor package).

    Raises:
        ValueError: if ``path`` does not exist or is not a model.
    """
    from torch_it2pf import load_model
    from torch_it2pf.assist import StreamingPredictor
    from torch_it2pf.export.exported_program import load_exported

    path = Path(path)
    if not path.exists():
        raise ValueError(
            f"model {path} does not exist: give a checkpoint directory "
            "(it2pf-train) or a TorchScript file (it2pf-export)"
        )
    model = load_exported(path) if path.is_file() else load_model(path)
    return StreamingPredictor(model)


class It2pfAssisted(Teleoperator):
    """Leader arm + assisted arm (see the module docstring)."""

    config_class = It2pfAssistedConfig
    name = "it2pf_assisted"

    def __init__(self, config: It2pfAssistedConfig) -> None:
        super().__init__(config)
        self.config = config
        self.leader = make_teleoperator_from_config(config.leader)
        self.assist = None
        self.missed = self.reads = 0

    @property
    def _assisted_keys(self) -> list[str]:
        return list(self.config.assisted_keys or self.leader.action_features)

    @property
    def action_features(self) -> dict[str, type]:
        lead, help_ = self.config.leader_prefix, self.config.assisted_prefix
        return {
            **{lead + k: float for k in self.leader.action_features},
            **{help_ + k: float for k in self._assisted_keys},
        }

    @property
    def feedback_features(self) -> dict[str, type]:
        """The leader's feedback, under ``leader_prefix``."""
        return {self.config.leader_prefix + k: v for k, v in self.leader.feedback_features.items()}

    @property
    def is_connected(self) -> bool:
        return self.assist is not None and self.leader.is_connected

    @property
    def is_calibrated(self) -> bool:
        return self.leader.is_calibrated

    def connect(self, calibrate: bool = True) -> None:
        """Load and warm up the model, connect the leader; the stream starts at
        ``start_joints``."""
        from torch_it2pf.assist import SafetyConfig
        from torch_it2pf.assist.bimanual import BimanualAssist

        predictor = load_predictor(self.config.checkpoint)
        safety = None
        if self.config.safety:
            fields = (
                json.loads(Path(self.config.safety_config).read_text())
                if self.config.safety_config
                else {}
            )
            safety = SafetyConfig(**fields)
        assist = BimanualAssist(
            predictor,
            list(self.leader.action_features),
            self._assisted_keys,
            self.config.leader_prefix,
            self.config.assisted_prefix,
            self.config.start_joints,
            safety,
        )
        assist.warm_up()
        self.leader.connect(calibrate)
        self.assist, self.missed, self.reads = assist, 0, 0

    def calibrate(self) -> None:
        """Calibrate the leader."""
        self.leader.calibrate()

    def configure(self) -> None:
        """Configure the leader."""
        self.leader.configure()

    def get_action(self) -> dict[str, float]:
        """The bimanual action: the leader's reading and the model's assisted arm (a failed read
        is a missing sample, see ``max_missed_reads``)."""
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        try:
            reading = self.leader.get_action()
            self.missed = 0
            self.reads += 1
        except ConnectionError as err:
            self.missed += 1
            if self.missed >= self.config.max_missed_reads or self.reads == 0:
                raise  # too many in a row, or no reading yet that could be repeated
            logger.warning("leader read failed (%s); holding the assisted arm", err)
            reading = {}
        return self.assist(reading)

    def send_feedback(self, feedback: dict[str, float]) -> None:
        """Forward the leader's part of ``feedback`` (keys under ``leader_prefix``) to it."""
        prefix = self.config.leader_prefix
        self.leader.send_feedback(
            {k.removeprefix(prefix): v for k, v in feedback.items() if k.startswith(prefix)}
        )

    def disconnect(self) -> None:
        """Disconnect the leader and drop the model's stream."""
        if self.leader.is_connected:
            self.leader.disconnect()
        self.assist = None
