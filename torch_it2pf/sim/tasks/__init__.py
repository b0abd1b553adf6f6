"""Task definitions: per-episode object placement, bookkeeping and success detection."""

from torch_it2pf.sim.tasks.base import Task
from torch_it2pf.sim.tasks.hand_foot import BallTask, BlockTask, ConveyorTask, HandFootTask
from torch_it2pf.sim.tasks.peg_transfer import PegTransferTask

__all__ = [
    "TASK_CLASSES",
    "BallTask",
    "BlockTask",
    "ConveyorTask",
    "HandFootTask",
    "PegTransferTask",
    "Task",
]

TASK_CLASSES: dict[str, type[Task]] = {
    "ball": BallTask,
    "block": BlockTask,
    "conveyor": ConveyorTask,
    "peg_transfer": PegTransferTask,
}
