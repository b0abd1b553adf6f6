"""LeRobot robot ``it2pf_sim``: torch-it2pf's MuJoCo scenes (imported by LeRobot's plugin
discovery; importing torch_it2pf.sim first picks a headless renderer when there is no display)."""

import torch_it2pf.sim  # noqa: F401  isort: skip

from lerobot_robot_it2pf_sim.config_it2pf_sim import It2pfSimConfig
from lerobot_robot_it2pf_sim.it2pf_sim import It2pfSim

__all__ = ["It2pfSim", "It2pfSimConfig"]
