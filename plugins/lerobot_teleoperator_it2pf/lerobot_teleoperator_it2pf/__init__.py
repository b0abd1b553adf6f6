"""LeRobot teleoperators of torch-it2pf (imported by LeRobot's plugin discovery).

* ``it2pf_assisted``: a single-arm leader (any LeRobot teleoperator, ``--teleop.leader.type``)
  plus a second arm driven by a torch-it2pf model; emits the bimanual follower's whole action.
* ``it2pf_replay_leader``: a leader arm replayed from a LeRobot dataset (rehearsal, tests).
"""

from lerobot_teleoperator_it2pf.config_it2pf_assisted import It2pfAssistedConfig
from lerobot_teleoperator_it2pf.config_it2pf_replay_leader import It2pfReplayLeaderConfig
from lerobot_teleoperator_it2pf.it2pf_assisted import It2pfAssisted, load_predictor
from lerobot_teleoperator_it2pf.it2pf_replay_leader import It2pfReplayLeader

__all__ = [
    "It2pfAssisted",
    "It2pfAssistedConfig",
    "It2pfReplayLeader",
    "It2pfReplayLeaderConfig",
    "load_predictor",
]
