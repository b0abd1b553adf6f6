"""Test helpers for context features and task frames: prepared data with a context-like input
column, and a small ball train config in the object's start frame."""

import dataclasses
from pathlib import Path

from torch_it2pf.training.prepared import PreparedData

BALL = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"


def with_episode_constant_column(data: PreparedData, values: dict[int, float]) -> PreparedData:
    """``data`` with input column 0 replaced by one constant per episode (like a context);
    episodes missing from ``values`` get 0."""
    x_all = data.x_all.copy()
    for segment in data.source.episodes:
        x_all[segment.start : segment.stop, 0] = values.get(segment.episode, 0.0)
    return dataclasses.replace(data, x_all=x_all)


def ball_frame_config(output_dir: Path, model: dict) -> dict:
    """``it2pf-train`` options: the shipped ball's episodes 0-1 (test 4), leader -> follower
    command, both x, y in the frame of the object's start position (a context feature)."""
    return {
        "dataset": {"root": str(BALL)},
        "output_dir": str(output_dir),
        "plots": False,
        "progress": False,
        "split": {"train_episodes": [0, 1], "test_episodes": [4]},
        "input": ["action[leader_x,leader_y,leader_z]"],
        "output": ["action[follower_x,follower_y,follower_z]"],
        "context": {"start": {"source": "observation.object_pose[x,y]"}},
        "frames": {
            "object": {
                "origin": ["context.start[x,y]"],
                "input": ["action[leader_x,leader_y]"],
                "output": ["action[follower_x,follower_y]"],
            }
        },
        "model": model,
    }
