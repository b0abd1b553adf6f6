"""LeRobot datasets: reading any v3 dataset by whole columns, feature selection, episode splits,
derived forward-kinematics features.

Recording teleoperation episodes needs MuJoCo and lives in :mod:`torch_it2pf.data.recording`,
which this package does not import: ``import torch_it2pf.training`` stays free of the simulator.
"""

from torch_it2pf.data.selection import ColumnSelection, resolve_selection, select_columns
from torch_it2pf.data.source import LeRobotSource
from torch_it2pf.data.splits import DatasetSplit, Segment, split_dataset, validation_folds

__all__ = [
    "ColumnSelection",
    "DatasetSplit",
    "LeRobotSource",
    "Segment",
    "resolve_selection",
    "select_columns",
    "split_dataset",
    "validation_folds",
]
