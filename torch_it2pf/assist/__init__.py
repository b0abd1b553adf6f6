"""Closed-loop assistance in simulation: a model drives the second limb, behind a safety layer.

The scripted operator drives the leader limb; :class:`Assistant` streams the trained model
(:class:`StreamingPredictor`, eager or TorchScript) on the leader signal at 100 Hz and commands
the follower through the :class:`SafetyLayer` (workspace, velocity and acceleration limits, holds
on out-of-distribution input or a too-wide interval); :func:`run_episode` plays an episode and
:class:`EpisodeMetrics` / :func:`summarise` score it against the operator's own second limb.
Models with context features and task frames (:mod:`torch_it2pf.data.context`) read object and
goal poses from a :class:`~torch_it2pf.sim.tracker.PoseTracker`; :mod:`torch_it2pf.assist.dagger`
aggregates assisted episodes labelled by the scripted expert and refits.
"""

from torch_it2pf.assist.assistant import Assistant, training_workspace, workspace_bounds
from torch_it2pf.assist.frames import FrameRecorder
from torch_it2pf.assist.metrics import EpisodeMetrics, completion_time, summarise
from torch_it2pf.assist.monitor import (
    Calibration,
    calibrate,
    grade_weighted_distance,
    interval_width,
    zscore_distance,
)
from torch_it2pf.assist.predictor import StepResult, StreamingPredictor
from torch_it2pf.assist.runner import AssistEpisode, run_episode
from torch_it2pf.assist.safety import INTERVENTIONS, SafetyConfig, SafetyLayer
from torch_it2pf.assist.signals import INPUT_SOURCES, OUTPUT_KEYS, SignalMap

__all__ = [
    "INPUT_SOURCES",
    "INTERVENTIONS",
    "OUTPUT_KEYS",
    "AssistEpisode",
    "Assistant",
    "Calibration",
    "EpisodeMetrics",
    "FrameRecorder",
    "SafetyConfig",
    "SafetyLayer",
    "SignalMap",
    "StepResult",
    "StreamingPredictor",
    "calibrate",
    "completion_time",
    "grade_weighted_distance",
    "interval_width",
    "run_episode",
    "summarise",
    "training_workspace",
    "workspace_bounds",
    "zscore_distance",
]
