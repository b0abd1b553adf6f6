"""The pose tracker: latency, noise, dropout; a dropout holds the follower, never raises."""

import numpy as np
import pytest

from torch_it2pf.assist import Assistant, SafetyConfig, SafetyLayer, SignalMap
from torch_it2pf.assist.predictor import StepResult
from torch_it2pf.sim import CONTROL_DT, PoseTracker, TrackerConfig


def _obs(t: int) -> dict:
    return {
        "object_pose": np.r_[t, 2.0 * t, 0.5, 1.0, 0, 0, 0],
        "goal_pose": np.r_[9.0, 9, 0, 1, 0, 0, 0],
        "leader_pose": np.zeros(3),
    }


def test_latency_delays_by_whole_steps_and_nothing_before():
    tracker = PoseTracker(TrackerConfig(latency=0.03))
    out = [tracker(_obs(t)) for t in range(8)]
    assert out[:3] == [None, None, None]
    for t in range(3, 8):
        np.testing.assert_array_equal(out[t]["object_pose"], _obs(t - 3)["object_pose"])
        np.testing.assert_array_equal(out[t]["goal_pose"], _obs(t - 3)["goal_pose"])


def test_noise_is_on_the_position_only_with_the_given_std_and_reproducible():
    cfg = TrackerConfig(noise=0.002)
    a, b = PoseTracker(cfg, seed=3), PoseTracker(cfg, seed=3)
    reads = np.array([a(_obs(0))["object_pose"] for _ in range(4000)])
    np.testing.assert_array_equal(reads[0], b(_obs(0))["object_pose"])
    err = reads[:, :3] - _obs(0)["object_pose"][:3]
    assert np.abs(err.mean(0)).max() < 4 * 0.002 / np.sqrt(4000)
    np.testing.assert_allclose(err.std(0), 0.002, rtol=0.05)  # 5%: ~4.5 sigma of the estimate
    np.testing.assert_array_equal(reads[:, 3:], np.broadcast_to([1.0, 0, 0, 0], (4000, 4)))


def test_dropout_rate_and_reset_restarts_the_stream():
    tracker = PoseTracker(TrackerConfig(dropout=0.3), seed=1)
    first = [tracker(_obs(t)) is None for t in range(3000)]
    assert abs(np.mean(first) - 0.3) < 4 * np.sqrt(0.3 * 0.7 / 3000)
    tracker.reset()
    assert [tracker(_obs(t)) is None for t in range(3000)] == first


@pytest.mark.parametrize("fields", [{"noise": -1.0}, {"latency": float("nan")}, {"dropout": 1.0}])
def test_config_errors(fields):
    with pytest.raises(ValueError, match="tracker"):
        TrackerConfig(**fields)


class _Echo:
    """A predictor stand-in: y = x (a finite x) with the real NaN contract on a missing x."""

    n_inputs = n_outputs = 3
    metadata: dict = {}

    def reset(self):
        pass

    def step(self, x):
        if x is None or not np.all(np.isfinite(x)):
            return StepResult(np.full(3, np.nan), np.nan, np.nan)
        return StepResult(np.asarray(x, dtype=np.float64), 0.0, np.nan)


def test_a_tracker_dropout_holds_the_follower_and_the_stream_goes_on():
    # the model reads the object's live pose: every lost reading must be held, not raised
    signals = SignalMap(
        "leader_target", (0, 1, 2), (0, 1, 2), 3, blocks=(("tracked:object_pose", (0, 1, 2)),)
    )
    assert signals.needs_tracker and signals.live_object
    layer = SafetyLayer(
        SafetyConfig(max_speed=1e3, max_accel=1e6), np.full(3, -1e3), np.full(3, 1e3), CONTROL_DT
    )
    tracker = PoseTracker(TrackerConfig(dropout=0.4), seed=0)
    assistant = Assistant(_Echo(), signals, layer, tracker)
    assistant.reset({"follower_pose": np.zeros(3)})
    held = 0
    last = np.zeros(3)
    for t in range(200):
        out = assistant(np.zeros(3), _obs(t))
        if "nonfinite_hold" in layer.active:
            held += 1
            np.testing.assert_array_equal(out, last)  # exactly the last safe command
        else:
            np.testing.assert_array_equal(out, _obs(t)["object_pose"][:3])
        last = out
    assert 40 < held < 120 and layer.counts["nonfinite_hold"] == held
