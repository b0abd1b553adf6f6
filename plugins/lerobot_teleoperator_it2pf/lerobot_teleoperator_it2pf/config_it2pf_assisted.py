"""Config of the ``it2pf_assisted`` teleoperator (``--teleop.type=it2pf_assisted``)."""

from dataclasses import dataclass

from draccus.choice_types import ChoiceType
from lerobot.teleoperators.config import TeleoperatorConfig

__all__ = ["It2pfAssistedConfig", "LeaderArmConfig"]

NAME = "it2pf_assisted"


class LeaderArmConfig(ChoiceType):
    """Choice type of ``--teleop.leader.type``: every registered LeRobot teleoperator but this
    one (a leader field typed ``TeleoperatorConfig`` would contain itself, and draccus would
    recurse without end building the parser)."""

    @classmethod
    def get_choice_class(cls, name: str) -> type:
        if name == NAME:
            raise KeyError(f"{NAME} cannot be its own leader")
        return TeleoperatorConfig.get_choice_class(name)

    @classmethod
    def get_known_choices(cls) -> dict[str, type]:
        return {k: v for k, v in TeleoperatorConfig.get_known_choices().items() if k != NAME}

    @classmethod
    def get_choice_name(cls, subcls: type) -> str:
        return TeleoperatorConfig.get_choice_name(subcls)

    @classmethod
    def default_choice_name(cls) -> None:
        return None


@TeleoperatorConfig.register_subclass(NAME)
@dataclass
class It2pfAssistedConfig(TeleoperatorConfig):
    """A single-arm leader whose other arm a torch-it2pf model drives.

    Attributes:
        leader: the leader arm's own teleoperator config (``--teleop.leader.type=so101_leader
            --teleop.leader.port=...``).
        checkpoint: model directory written by ``it2pf-train`` (or a model's ``save``), or a
            TorchScript file from ``it2pf-export`` (``.pt``).
        start_joints: the assisted arm's joints when the stream starts, in the order of its
            action keys (put the arm there first); warm start of the IK and the safety layer's
            rest target.
        leader_prefix: prefix of the leader arm's keys in the follower robot's action.
        assisted_prefix: prefix of the assisted arm's keys.
        assisted_keys: the assisted arm's action keys without prefix (default: the leader's).
        safety: put the safety layer between the model and the arm.
        safety_config: JSON file of ``torch_it2pf.assist.SafetyConfig`` fields (the defaults are
            in metres and radians; scale them to the robot's units).
        max_missed_reads: a leader read that fails with ``ConnectionError`` is a missing sample
            (the assisted arm holds, the leader's last reading is repeated); this many in a row,
            or one before any reading, re-raise the error.
    """

    leader: LeaderArmConfig
    checkpoint: str
    start_joints: list[float]
    leader_prefix: str = "left_"
    assisted_prefix: str = "right_"
    assisted_keys: list[str] | None = None
    safety: bool = True
    safety_config: str | None = None
    max_missed_reads: int = 5
