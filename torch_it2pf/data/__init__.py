"""LeRobot datasets: recording of teleoperation episodes (and, later, loading)."""

from torch_it2pf.data.recording import (
    FPS,
    TASK_TEXT,
    EpisodeStats,
    create_dataset,
    dataset_features,
    episode_frames,
    make_frame,
    write_card,
)

__all__ = ["FPS", "TASK_TEXT", "EpisodeStats", "create_dataset", "dataset_features",
           "episode_frames", "make_frame", "write_card"]
