"""Phase clocks (torch_it2pf.data.clock): the trainer's columns and the closed loop's values."""

import glob
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from torch_it2pf.assist import Assistant, SafetyConfig, StreamingPredictor, calibrate, run_episode
from torch_it2pf.assist.data import training_inputs
from torch_it2pf.data.clock import ClockState, PhaseClock
from torch_it2pf.data.source import LeRobotSource
from torch_it2pf.data.splits import Segment
from torch_it2pf.export import export_model
from torch_it2pf.sim import make_env, make_operator
from torch_it2pf.training.config import (
    ClockConfig,
    DataConfig,
    DatasetConfig,
    SplitConfig,
    TrainConfig,
)
from torch_it2pf.training.overrides import build_config
from torch_it2pf.training.prepared import config_from_metadata, prepare_data
from torch_it2pf.training.trainer import train

ROOT = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"
LEADER = "action[leader_x,leader_y,leader_z]"
DT = 0.01
# the foot interface trembles more than a surgeon's tool: a 1 cm rest radius
CLOCKS = {"t": {"kind": "elapsed"}, "wait": {"kind": "dwell", "source": LEADER, "radius": 0.01}}


def test_dwell_counts_the_rest_and_restarts_on_each_move():
    rng = np.random.default_rng(0)
    rest = np.zeros((30, 3)) + rng.normal(0, 3e-4, (30, 3))  # tremor well inside 2 mm
    move = np.outer(np.arange(1, 11), [0.005, 0.0, 0.0])  # 5 mm per sample
    settle = move[-1] + rng.normal(0, 3e-4, (20, 3))
    path = np.concatenate([rest, move, settle])
    clock = ClockState("dwell", DT, radius=0.002, cap=60.0)
    got = np.array([clock.update(x) for x in path])
    want = np.concatenate([np.arange(30) * DT, np.zeros(10), np.arange(1, 21) * DT])
    np.testing.assert_allclose(got, want, atol=1e-12)
    # a dropped sample leaves the anchor and the clock runs on; the cap holds it
    capped = ClockState("dwell", DT, radius=0.002, cap=0.05)
    values = [capped.update(x) for x in [rest[0], np.full(3, np.nan), *rest[1:10]]]
    np.testing.assert_allclose(values, [0.0, 0.01, 0.02, 0.03, 0.04] + [0.05] * 6)
    clock.reset()
    assert clock.update(path[-1]) == 0.0


def _dwell_by_brute_force(path: np.ndarray, radius: float, anchor: str) -> list[float]:
    """The dwell clock written from its definition: the rest starts at ``begin``, and its anchor
    is the mean (or the first) of the samples ``path[begin:k]`` seen so far."""
    values, begin = [], 0
    for k, x in enumerate(path):
        rest = path[begin:k]
        if k == 0 or np.linalg.norm(x - (rest.mean(0) if anchor == "mean" else rest[0])) > radius:
            begin = k
        values.append((k - begin) * DT)
    return values


def test_the_mean_anchor_keeps_a_trembling_rest_whole():
    rng = np.random.default_rng(1)
    tremor = 1e-3 * np.sin(np.arange(300)[:, None] * [0.9, 1.3, 0.7])  # +-1 mm about 0
    tremor += rng.normal(0, 2e-4, tremor.shape)
    path = np.concatenate([tremor, tremor[-1] + np.outer(np.arange(1, 6), [0.01, 0, 0])])
    for anchor in ("mean", "first"):
        clock = ClockState("dwell", DT, radius=0.002, cap=60.0, anchor=anchor)
        got = [clock.update(x) for x in path]
        np.testing.assert_allclose(got, _dwell_by_brute_force(path, 0.002, anchor), atol=1e-12)
        restarts = sum(b < a for a, b in zip(got[:299], got[1:300], strict=True))
        assert restarts == 0 if anchor == "mean" else restarts > 5, (anchor, restarts)
        assert got[-5:] == [0.0] * 5  # every 1 cm step of the move restarts it
    # a checkpoint written before the option has no anchor in its record: the first sample
    record = {"kind": "dwell", "cap": 60.0, "source": LEADER, "feature": "action", "radius": 0.002}
    features = LeRobotSource(ROOT).features
    assert PhaseClock.from_record("wait", record, features).anchor == "first"
    assert PhaseClock.from_record("wait", {**record, "anchor": "mean"}, features).anchor == "mean"


def test_elapsed_clock_equals_the_recorded_timestamps_and_round_trips():
    config = DataConfig(
        DatasetConfig(str(ROOT)),
        input=[LEADER, "clock.t", "clock.wait[seconds]"],
        output=["action[follower_y]"],
        clocks={k: ClockConfig(**v) for k, v in CLOCKS.items()},
        split=SplitConfig(train_episodes=[0, 1], test_episodes=[2]),
    )
    data = prepare_data(config)
    files = sorted(glob.glob(str(ROOT / "data" / "*" / "*.parquet")))
    table = pq.read_table(files[0], columns=["timestamp", "episode_index"]).to_pandas()
    train = data.part("train")
    for piece, episode in zip(train.pieces(), [0, 1], strict=True):
        stamps = table.timestamp[table.episode_index == episode].to_numpy()
        np.testing.assert_allclose(train.x[piece, 3], stamps, atol=1e-6)  # float32 stamps
        leader = train.x[piece, :3]
        clock = ClockState("dwell", DT, 0.01, 60.0)
        np.testing.assert_array_equal(train.x[piece, 4], [clock.update(x) for x in leader])
        assert 0.5 < train.x[piece, 4].max() < train.x[piece, 3].max()
    meta = data.metadata("gp_it2pfl")
    assert meta["input_names"][3:] == ["clock.t.seconds", "clock.wait.seconds"]
    assert meta["clocks"]["wait"] == {
        "kind": "dwell",
        "cap": 60.0,
        "source": LEADER,
        "feature": "action",
        "radius": 0.01,
        "anchor": "mean",
    }
    again, split = config_from_metadata(meta, DataConfig(split=None))
    np.testing.assert_array_equal(prepare_data(again, split).part("train").x, train.x)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "a.b", "kind": "elapsed"}, "clock name"),
        ({"name": "w", "kind": "phase"}, "kind must be one of"),
        ({"name": "w", "kind": "dwell"}, "a dwell clock needs source"),
        ({"name": "w", "kind": "dwell", "source": "context.start[x]"}, "unknown feature"),
        ({"name": "w", "kind": "elapsed", "source": LEADER}, "takes no source"),
        ({"name": "w", "kind": "dwell", "source": LEADER, "radius": 0.0}, "must be > 0"),
        ({"name": "w", "kind": "dwell", "source": LEADER, "anchor": "last"}, "anchor must be"),
    ],
)
def test_clock_errors_name_the_problem(kwargs, match):
    features = LeRobotSource(ROOT).features
    with pytest.raises(ValueError, match=match):
        PhaseClock(features=features, **kwargs)
    with pytest.raises(ValueError, match="needs kind"):
        ClockConfig()


def test_compute_restarts_every_episode():
    clock = PhaseClock("t", "elapsed", {})
    episodes = [Segment(0, 0, 3), Segment(1, 3, 5)]
    np.testing.assert_allclose(clock.compute({}, episodes, DT)[:, 0], [0, 0.01, 0.02, 0, 0.01])


def _recording(step, inputs: list):
    """``step`` that also keeps every input it is given."""

    def wrapped(x):
        inputs.append(np.array(x))
        return step(x)

    return wrapped


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    out = tmp_path_factory.mktemp("clock_run")
    config = build_config(
        TrainConfig,
        {
            "dataset": {"root": str(ROOT)},
            "output_dir": str(out / "run"),
            "plots": False,
            "progress": False,
            "split": {"train_episodes": [0, 1], "test_episodes": [4]},
            "input": [LEADER, "clock.t", "clock.wait"],
            "output": ["action[follower_x,follower_y,follower_z]"],
            "clocks": CLOCKS,
            "model": {"name": "gp_it2pfl", "n_rules": 4},
        },
    )
    model = train(config, log=lambda line: None).model
    export_model(model, out / "model.pt")
    return model, torch.jit.load(str(out / "model.pt"))


def test_the_loop_runs_the_clocks_as_the_trainer_did_through_the_exported_file(fitted):
    eager, exported = fitted
    commands = []
    for model in (exported, eager):
        predictor = StreamingPredictor(model)
        env = make_env("ball", 3002)
        calibration = calibrate(predictor, training_inputs(predictor.metadata))
        assistant = Assistant.build(predictor, env, SafetyConfig(), calibration)
        inputs: list[np.ndarray] = []
        predictor.step = _recording(predictor.step, inputs)
        episode = run_episode(env, make_operator(env, 3002), assistant, max_steps=300)
        seen = np.array(inputs)[:, 3:]
        segment = [Segment(0, 0, len(episode))]
        features = {"action": {"shape": (3,), "names": [f"leader_{c}" for c in "xyz"]}}
        for column, name in enumerate(("t", "wait")):
            clock = PhaseClock.from_record(name, predictor.metadata["clocks"][name], features)
            offline = clock.compute({"action": episode.leader_target}, segment, DT)[:, 0]
            np.testing.assert_allclose(seen[:, column], offline, atol=1e-12)
        assert seen[:, 1].max() > 0.3 and seen[:, 0][-1] == pytest.approx(2.99)
        commands.append(episode.follower_command)
    np.testing.assert_allclose(commands[0], commands[1], atol=1e-9)
