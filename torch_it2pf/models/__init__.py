"""The GP-IT2PFL model (paper Algorithm 1) and its configuration."""

from torch_it2pf.models.config import GPIT2PFLConfig
from torch_it2pf.models.gp_it2pfl import GPIT2PFL, Prediction, StreamState

__all__ = ["GPIT2PFL", "GPIT2PFLConfig", "Prediction", "StreamState"]
