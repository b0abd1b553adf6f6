"""Context features and task frames in the trainer's data path (torch_it2pf.data.context)."""

from pathlib import Path

import numpy as np
import pytest

from torch_it2pf.assist.data import load_columns
from torch_it2pf.training.config import (
    ContextConfig,
    DataConfig,
    DatasetConfig,
    FrameConfig,
    SplitConfig,
)
from torch_it2pf.training.prepared import config_from_metadata, prepare_data

ROOT = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"
LEADER, FOLLOWER = "action[leader_x,leader_y,leader_z]", "action[follower_x,follower_y,follower_z]"


def _config(**frames) -> DataConfig:
    return DataConfig(
        DatasetConfig(str(ROOT)),
        input=[LEADER, "context.start[x,y]"],
        output=[FOLLOWER],
        context={"start": ContextConfig("observation.object_pose[x,y]")},
        frames=frames,
        split=SplitConfig(train_episodes=[0, 1], test_episodes=[2]),
    )


@pytest.fixture(scope="module")
def raw():
    eps = [0, 1, 2]
    return {
        k: load_columns(ROOT, spec, eps)
        for k, spec in (
            ("leader", LEADER),
            ("follower", FOLLOWER),
            ("object", "observation.object_pose[x,y]"),
        )
    }


def test_context_holds_each_episodes_first_value_and_frames_shift(raw):
    frame = FrameConfig(
        ["context.start[x,y]"], ["action[leader_x,leader_y]"], ["action[follower_x,follower_y]"]
    )
    data = prepare_data(_config(object=frame))
    for part, eps in (("train", [0, 1]), ("test", [2])):
        p = data.part(part)
        for piece, e in zip(p.pieces(), eps, strict=True):
            start = raw["object"][e][0]
            np.testing.assert_allclose(
                p.x[piece, 3:], np.broadcast_to(start, (len(raw["leader"][e]), 2))
            )  # context: the first frame's object position, held
            np.testing.assert_allclose(p.x[piece, :2], raw["leader"][e][:, :2] - start)
            np.testing.assert_allclose(p.x[piece, 2], raw["leader"][e][:, 2])  # z not framed
            np.testing.assert_allclose(p.y[piece, :2], raw["follower"][e][:, :2] - start)
    meta = data.metadata("gp_it2pfl")
    assert meta["input_names"] == ["leader_x", "leader_y", "leader_z", "x", "y"]
    assert meta["context"]["start"] == {
        "source": "observation.object_pose[x,y]",
        "feature": "observation.object_pose",
        "names": ["x", "y"],
        "at": "start",
    }
    assert meta["frames"]["object"]["origin"] == [{"feature": "context.start", "names": ["x", "y"]}]
    assert meta["frames"]["object"]["input_columns"] == [0, 1]
    # the training range is the frame's: follower y relative to the ball's start
    y = data.part("train").y
    assert meta["workspace_bounds"]["upper"][1] == pytest.approx(y[:, 1].max())
    again, split = config_from_metadata(meta, DataConfig(split=None))
    redo = prepare_data(again, split)
    np.testing.assert_array_equal(redo.part("train").x, data.part("train").x)


def test_a_live_origin_gives_the_plate_separation(raw):
    frame = FrameConfig([LEADER], [], [FOLLOWER])
    data = prepare_data(_config(leader=frame))
    p = data.part("train")
    sep = raw["follower"][0] - raw["leader"][0]
    np.testing.assert_allclose(p.y[p.pieces()[0]], sep)


@pytest.mark.parametrize(
    ("frames", "match"),
    [
        (
            {"a": FrameConfig(["context.start[x,y]"], ["action[follower_x,follower_y]"], [])},
            "not one of the model's inputs",
        ),
        (
            {"a": FrameConfig(["context.start[x]"], ["action[leader_x,leader_y]"], [])},
            "shifts 2 elements but the origin has 1",
        ),
        (
            {
                "a": FrameConfig(["context.start[x]"], ["action[leader_x]"], []),
                "b": FrameConfig(["context.start[y]"], ["action[leader_x]"], []),
            },
            "same input column",
        ),
        ({"a": FrameConfig(["context.start[x]"], ["context.start[x]"], [])}, "by itself"),
    ],
)
def test_frame_errors_name_the_problem(frames, match):
    with pytest.raises(ValueError, match=match):
        prepare_data(_config(**frames))


def test_context_config_errors():
    with pytest.raises(ValueError, match="needs source"):
        ContextConfig("")
    cfg = DataConfig(
        DatasetConfig(str(ROOT)),
        input=[LEADER],
        output=[FOLLOWER],
        context={"s": ContextConfig("observation.object_pose[x]", at="end")},
    )
    with pytest.raises(ValueError, match="at must be one of"):
        prepare_data(cfg)
    with pytest.raises(ValueError, match="needs origin"):
        FrameConfig([], ["action[leader_x]"], [])
