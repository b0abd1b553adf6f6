"""Training, evaluation and gradient tuning of the toolkit's models on LeRobot datasets.

``train`` (``it2pf-train``), ``evaluate`` (``it2pf-eval``) and ``tune`` (``it2pf-tune``) take the
validated configs of :mod:`torch_it2pf.training.config`, which the console scripts build from a
config file plus dotted options (:mod:`torch_it2pf.training.overrides`). The differentiable tuning
objective is :func:`~torch_it2pf.training.tuning.tuning_objective`.
"""

from torch_it2pf.training.config import (
    DataConfig,
    DatasetConfig,
    EvalConfig,
    ForwardKinematicsConfig,
    ModelConfig,
    SplitConfig,
    TrainConfig,
    TuneConfig,
)
from torch_it2pf.training.evaluator import EvalResult, evaluate
from torch_it2pf.training.prepared import Part, PreparedData, prepare_data
from torch_it2pf.training.trainer import TrainResult, train
from torch_it2pf.training.tuner import TuneResult, tune
from torch_it2pf.training.tuning import TUNABLE, TuningData, tuning_data, tuning_objective

__all__ = [
    "TUNABLE",
    "DataConfig",
    "DatasetConfig",
    "EvalConfig",
    "EvalResult",
    "ForwardKinematicsConfig",
    "ModelConfig",
    "Part",
    "PreparedData",
    "SplitConfig",
    "TrainConfig",
    "TrainResult",
    "TuneConfig",
    "TuneResult",
    "TuningData",
    "evaluate",
    "prepare_data",
    "train",
    "tune",
    "tuning_data",
    "tuning_objective",
]
