"""Config of the ``it2pf_replay_leader`` teleoperator."""

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig

__all__ = ["It2pfReplayLeaderConfig"]


@TeleoperatorConfig.register_subclass("it2pf_replay_leader")
@dataclass
class It2pfReplayLeaderConfig(TeleoperatorConfig):
    """A stand-in leader arm that replays recorded joints, one frame per ``get_action``.

    Attributes:
        dataset: LeRobot dataset directory.
        joints: selection spec of the leader's joint columns, e.g. ``observation.state[0:7]``.
        episode: episode to replay.
        strip_prefix: removed from the element names to make the action keys (e.g.
            ``leader_``: ``leader_joint1`` -> ``joint1``).
    """

    dataset: str
    joints: str
    episode: int = 0
    strip_prefix: str = ""
