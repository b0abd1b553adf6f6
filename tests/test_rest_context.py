"""The ``rest`` context moment (torch_it2pf.data.context.RestLatch): the source's value in its
last still window, computed the same way from the recorded frames in training and from the
tracker's readings in the closed loop."""

from pathlib import Path

import numpy as np
import pytest
from _context import ball_frame_config

from torch_it2pf.assist import Assistant, SafetyConfig, StreamingPredictor, run_episode
from torch_it2pf.assist.data import load_columns
from torch_it2pf.data.context import RestLatch
from torch_it2pf.sim import PoseTracker, TrackerConfig, make_env, make_operator
from torch_it2pf.training.config import (
    ContextConfig,
    DataConfig,
    DatasetConfig,
    SplitConfig,
    TrainConfig,
)
from torch_it2pf.training.overrides import build_config
from torch_it2pf.training.prepared import config_from_metadata, prepare_data
from torch_it2pf.training.trainer import train

BLOCK = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_block"
REST = {"source": "observation.object_pose[x,y]", "at": "rest"}


def _brute_force(readings: list, window: int, tolerance: float) -> list:
    """Per reading: scan every window of the valid readings so far (quadratic, no state)."""
    out, valid = [], []
    for r in readings:
        if r is not None and np.all(np.isfinite(r)):
            valid.append(np.asarray(r, dtype=np.float64))
        value = valid[0] if valid else None
        for end in range(window, len(valid) + 1):
            w = np.stack(valid[end - window : end])
            step = w[window // 2 :].mean(0) - w[: window // 2].mean(0)
            if np.all(np.abs(step) <= tolerance):
                value = w.mean(0)
        out.append(value)
    return out


def test_the_latch_equals_a_brute_force_scan_through_motion_pauses_and_dropouts():
    rng = np.random.default_rng(0)
    speed = np.repeat(rng.choice([0.0, 0.004], size=12), 25)  # m per frame: still or moving
    path = np.cumsum(speed[:, None] * rng.normal(size=(len(speed), 2)), 0)
    path += rng.normal(scale=3e-4, size=path.shape)  # tracker-like noise
    readings: list = list(path)
    for i in rng.choice(len(readings), size=30, replace=False):
        readings[i] = None if i % 2 else np.array([np.nan, 0.0])  # dropouts, a NaN reading
    latch = RestLatch(window=10, tolerance=1e-3)
    got = [latch.update(r) for r in readings]
    want = _brute_force(readings, 10, 1e-3)
    for g, w in zip(got, want, strict=True):
        assert (g is None) == (w is None)
        if g is not None:
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-15)
    first = next(w for w in want if w is not None)
    moved = sum(g is not None and not np.allclose(g, first) for g in got)
    assert moved > 100  # the value did follow the pauses
    latch.reset()
    assert latch.update(None) is None


@pytest.fixture(scope="module")
def block_rest():
    eps = [0, 1]
    data = prepare_data(
        DataConfig(
            DatasetConfig(str(BLOCK)),
            input=["action[leader_x,leader_y,leader_z]", "context.rest[x,y]"],
            output=["action[follower_x,follower_y,follower_z]"],
            context={"rest": ContextConfig(REST["source"], at="rest")},
            split=SplitConfig(train_episodes=eps, test_episodes=[4]),
        )
    )
    pose = dict(zip(eps, load_columns(BLOCK, "observation.object_pose[x,y,z]", eps), strict=True))
    return data, pose


def test_on_the_recorded_block_the_value_is_where_the_block_was_last_put_down(block_rest):
    data, pose = block_rest
    train = data.part("train")
    for piece, e in zip(train.pieces(), [0, 1], strict=True):
        rest, obj = train.x[piece, 3:], pose[e]
        lifted = obj[:, 2] > obj[0, 2] + 0.02
        starts = np.flatnonzero(lifted[1:] & ~lifted[:-1]) + 1  # the two lifts
        stops = np.flatnonzero(lifted[:-1] & ~lifted[1:]) + 1
        assert len(starts) == 2 and len(stops) == 2
        for a, b in zip(starts, stops, strict=True):
            # latched where the plates squeezed it, before the lift: within 1 mm of that pose
            assert np.abs(rest[a] - obj[a, :2]).max() < 1e-3
            halfway = a + np.flatnonzero(np.abs(obj[a:b, 1] - obj[a, 1]) > 0.15)[0]
            # held while carried (the lift itself moves the block in z only, so the value may
            # still follow the few millimetres the lift moves it in x, y)
            assert np.ptp(rest[halfway - 10 : halfway + 10], axis=0).max() == 0.0
            assert np.abs(rest[halfway] - obj[a, :2]).max() < 5e-3
            # latched again over the placement, as the block is lowered
            assert np.abs(rest[b] - obj[b, :2]).max() < 5e-3
        # the second pick starts from the first placement, 0.3 m from the start in y
        np.testing.assert_allclose(rest[starts[1]], obj[starts[1] - 1, :2], atol=1e-3)
        assert rest[starts[1], 1] - rest[0, 1] > 0.25
        np.testing.assert_allclose(rest[0], obj[0, :2])  # the first frame's value


def test_the_record_round_trips_and_bad_settings_are_named(block_rest):
    data, _ = block_rest
    metadata = data.metadata("gp_it2pfl")
    record = metadata["context"]["rest"]
    assert record["at"] == "rest" and record["rest_window"] == 20
    assert record["rest_tolerance"] == pytest.approx(0.002)
    restored, _ = config_from_metadata(metadata, DataConfig())
    assert restored.context["rest"].at == "rest"
    assert restored.context["rest"].rest_window == 20
    for field, value, match in (
        ("rest_window", 7, "even number of frames"),
        ("rest_window", 0, "even number of frames"),
        ("rest_tolerance", 0.0, "rest_tolerance must be > 0"),
    ):
        cfg = DataConfig(
            DatasetConfig(str(BLOCK)),
            input=["action[leader_x]"],
            output=["action[follower_x]"],
            context={"r": ContextConfig(REST["source"], at="rest", **{field: value})},
        )
        with pytest.raises(ValueError, match=match):
            prepare_data(cfg)


@pytest.fixture(scope="module")
def ball_rest_model(tmp_path_factory):
    options = ball_frame_config(
        tmp_path_factory.mktemp("rest") / "run", {"name": "gp_it2pfl", "n_rules": 4}
    )
    options["context"] = {"start": REST}  # the frame's origin is now the last rest pose
    return train(build_config(TrainConfig, options), log=lambda line: None).model


def _loop(model, tracker: TrackerConfig, seed: int, steps: int):
    predictor = StreamingPredictor(model)
    env = make_env("ball", seed)
    assistant = Assistant.build(predictor, env, SafetyConfig(), None, PoseTracker(tracker, seed))
    values = []
    episode = run_episode(
        env,
        make_operator(env, seed),
        assistant,
        max_steps=steps,
        keep_observations=True,
        on_step=lambda e, t: values.append(
            None if assistant.context is None else assistant.context["start"].copy()
        ),
    )
    return episode, values


def test_the_loop_latches_what_training_computes_and_holds_through_dropouts(ball_rest_model):
    assert ball_rest_model.metadata["context"]["start"]["at"] == "rest"
    episode, values = _loop(ball_rest_model, TrackerConfig(), 3002, 700)
    object_xy = np.stack([o["object_pose"][:2] for o in episode.observations])
    latch = RestLatch()
    want = np.stack([latch.update(p) for p in object_xy])
    np.testing.assert_allclose(np.stack(values), want, rtol=0, atol=1e-12)
    assert np.abs(want - object_xy[0]).max() > 0.01  # the ball was carried and put down
    lossy, values = _loop(ball_rest_model, TrackerConfig(noise=0.002, dropout=0.3), 3002, 300)
    assert len(lossy) == 300 and np.all(np.isfinite(lossy.follower_command))
    assert values[-1] is not None and np.all(np.isfinite(values[-1]))
