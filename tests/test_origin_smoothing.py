"""A frame's ``smoothing_s``: the causal low-pass of its origin (data/context.py), checked against
the closed-form first-order response, and applied alike in training and in the closed loop."""

import numpy as np
import pytest
from _context import BALL

from torch_it2pf.assist import Assistant, StreamingPredictor
from torch_it2pf.assist.signals import SignalMap
from torch_it2pf.data.context import OriginSmoother
from torch_it2pf.sim import make_env
from torch_it2pf.training.config import TrainConfig
from torch_it2pf.training.overrides import build_config
from torch_it2pf.training.prepared import prepare_data
from torch_it2pf.training.trainer import train

DT, TAU = 0.01, 0.05


def closed_form(o: np.ndarray, tau: np.ndarray, dt: float) -> np.ndarray:
    """``s_t = (1-a)^t o_0 + sum_{j=1..t} a (1-a)^(t-j) o_j``, ``a = dt / (tau + dt)``, per
    element: the first-order filter's response written out, not run as a recursion."""
    a = dt / (tau + dt)
    t = np.arange(len(o))[:, None]
    lag = t - t.T  # (T, T): t - j
    out = np.empty_like(o)
    for k in range(o.shape[1]):
        weights = np.where(lag >= 0, a[k] * (1 - a[k]) ** np.clip(lag, 0, None), 0.0)
        weights[:, 0] = (1 - a[k]) ** t[:, 0]
        out[:, k] = weights @ o[:, k]
    return out


def test_smoother_is_the_closed_form_first_order_response():
    rng = np.random.default_rng(0)
    o = rng.normal(size=(60, 3))
    tau = np.array([TAU, 0.0, 0.2])
    smoother = OriginSmoother(tau, DT)
    got = np.stack([smoother.update(row) for row in o])
    np.testing.assert_allclose(got, closed_form(o, tau, DT), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got[:, 1], o[:, 1])  # tau = 0: the origin itself


def test_a_missing_sample_stays_missing_and_keeps_the_state():
    smoother = OriginSmoother([TAU], DT)
    smoother.update(np.array([1.0]))
    before = smoother.value.copy()
    assert smoother.update(np.array([np.nan])) is None
    assert smoother.update(None) is None
    np.testing.assert_array_equal(smoother.value, before)
    smoother.reset()
    np.testing.assert_array_equal(smoother.update(np.array([5.0])), [5.0])


@pytest.mark.parametrize("tau, dt", [([-0.1], DT), ([np.inf], DT), ([TAU], 0.0)])
def test_bad_time_constants_are_refused(tau, dt):
    with pytest.raises(ValueError, match="must be"):
        OriginSmoother(tau, dt)


def _separation(tmp_path, smoothing_s: float) -> dict:
    return {
        "dataset": {"root": str(BALL)},
        "output_dir": str(tmp_path / "run"),
        "plots": False,
        "progress": False,
        "split": {"train_episodes": [0, 1], "test_episodes": [4]},
        "input": ["action[leader_x,leader_y,leader_z]"],
        "output": ["action[follower_x,follower_y,follower_z]"],
        "frames": {
            "separation": {
                "origin": ["action[leader_x,leader_y,leader_z]"],
                "output": ["action[follower_x,follower_y,follower_z]"],
                "smoothing_s": smoothing_s,
            }
        },
        "model": {"name": "gp_it2pfl", "n_rules": 4},
    }


def test_a_negative_smoothing_is_refused_by_name(tmp_path):
    config = build_config(TrainConfig, _separation(tmp_path, -0.01))
    with pytest.raises(ValueError, match="smoothing_s"):
        prepare_data(config)


def test_training_and_the_loop_shift_by_the_same_smoothed_origin(tmp_path):
    config = build_config(TrainConfig, _separation(tmp_path, TAU))
    data = prepare_data(config)
    columns = data.source.read(["action"])["action"]
    names = data.source.features["action"]["names"]
    leader = [names.index(f"leader_{c}") for c in "xyz"]
    follower = [names.index(f"follower_{c}") for c in "xyz"]
    seg = data.source.episodes[0]
    raw = columns[seg.start : seg.stop]
    smoothed = closed_form(raw[:, leader], np.full(3, TAU), 1.0 / data.source.fps)
    np.testing.assert_allclose(
        data.y_all[seg.start : seg.stop], raw[:, follower] - smoothed, rtol=0, atol=1e-12
    )

    model = train(config, log=lambda line: None).model
    assert model.metadata["frames"]["separation"]["smoothing_s"] == TAU
    predictor = StreamingPredictor(model)
    env = make_env("ball", 3001)
    signals = SignalMap.from_metadata(
        predictor.metadata, env.target_names, predictor.n_inputs, predictor.n_outputs
    )
    assert signals.origin_smoothing == (TAU,) * 3
    assistant = Assistant.build(predictor, env)  # no safety layer: the composed command itself
    obs = env.reset(3001)
    assistant.reset(obs)
    rng = np.random.default_rng(1)
    path = np.array(obs["leader_pose"][:3]) + np.cumsum(rng.normal(0, 2e-3, (40, 3)), axis=0)
    expected = closed_form(path, np.full(3, TAU), DT)
    for t, position in enumerate(path):
        leader_target = np.array(obs["leader_pose"], dtype=np.float64)
        leader_target[:3] = position
        command = assistant(leader_target, obs)
        np.testing.assert_allclose(command[:3] - assistant.last.y, expected[t], atol=1e-12)
