"""MuJoCo teleoperation scenes, pytorch-kinematics kinematics and IK, scripted operators."""

from torch_it2pf.sim.kinematics import LimbKinematics

__all__ = ["LimbKinematics"]
