"""MuJoCo teleoperation scenes, pytorch-kinematics kinematics and IK, scripted operators.

Entry points: :func:`make_env` (a :class:`TeleopEnv` for one of :data:`TASKS`),
:func:`make_operator` / :class:`ScriptedOperator` (seeded human-like operators) and
:func:`record_episode` (one episode as NumPy arrays, an :class:`Episode`). Importing this
package first picks a headless MuJoCo rendering backend when there is no display
(:mod:`torch_it2pf.sim.headless`).
"""

# Must run before any module here imports mujoco (it reads MUJOCO_GL once, on import).
import torch_it2pf.sim.headless  # noqa: F401  isort: skip

from torch_it2pf.sim.env import CONTROL_DT, TASKS, TeleopEnv, make_env
from torch_it2pf.sim.episode import Episode, record_episode
from torch_it2pf.sim.kinematics import LimbKinematics
from torch_it2pf.sim.operators import ScriptedOperator, make_operator
from torch_it2pf.sim.tracker import PoseTracker, TrackerConfig

__all__ = [
    "CONTROL_DT",
    "TASKS",
    "Episode",
    "LimbKinematics",
    "PoseTracker",
    "ScriptedOperator",
    "TeleopEnv",
    "TrackerConfig",
    "make_env",
    "make_operator",
    "record_episode",
]
