"""The GP-IT2PFL model (paper Algorithm 1), its configuration and its one inference module."""

from torch_it2pf.models.bounds import soft_clamp, support_bounds
from torch_it2pf.models.config import GPIT2PFLConfig
from torch_it2pf.models.gp_it2pfl import GPIT2PFL, Prediction, StreamState
from torch_it2pf.models.inference import FuzzyInference, inference_tensors
from torch_it2pf.models.kinematics import Kinematics, episode_bounds, kinematics

__all__ = [
    "FuzzyInference",
    "GPIT2PFL",
    "GPIT2PFLConfig",
    "Kinematics",
    "Prediction",
    "StreamState",
    "episode_bounds",
    "inference_tensors",
    "kinematics",
    "soft_clamp",
    "support_bounds",
]
