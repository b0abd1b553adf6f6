"""Safety scores against NumPy transcriptions; streaming predictor equals batch and export."""

import math

import numpy as np
import pytest
import torch

from torch_it2pf.assist import (
    Assistant,
    SafetyConfig,
    SafetyLayer,
    SignalMap,
    StreamingPredictor,
    calibrate,
    grade_weighted_distance,
    interval_width,
    zscore_distance,
)
from torch_it2pf.registry import make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark

DT = 0.01


def test_grade_weighted_distance_matches_numpy():
    rng = np.random.default_rng(0)
    z, c = rng.normal(size=(50, 3)), rng.normal(size=(4, 3))
    for chi in (1.5, 2.0, 3.0):
        d = np.linalg.norm(z[:, None, :] - c[None], axis=-1)
        w = 1.0 / ((d[:, :, None] / d[:, None, :]) ** (2.0 / (chi - 1.0))).sum(-1)
        expected = (w * d).sum(-1)
        got = grade_weighted_distance(torch.tensor(z), torch.tensor(c), chi).numpy()
        np.testing.assert_allclose(got, expected, rtol=1e-12)
    far = grade_weighted_distance(
        torch.tensor([[100.0, 0, 0]], dtype=torch.float64), torch.tensor(c), 2.0
    )
    assert 95.0 < float(far) < 105.0  # grows like the distance itself


def test_zscore_distance_and_interval_width_match_numpy():
    rng = np.random.default_rng(1)
    x, mu, sd = rng.normal(size=(20, 4)), rng.normal(size=4), rng.uniform(0.5, 2, size=4)
    got = zscore_distance(torch.tensor(x), torch.tensor(mu), torch.tensor(sd)).numpy()
    np.testing.assert_allclose(got, np.sqrt((((x - mu) / sd) ** 2).mean(1)), rtol=1e-12)
    lo, hi = rng.normal(size=(20, 2)), rng.normal(size=(20, 2)) + 3
    scale = np.array([2.0, 0.5])
    got = interval_width(torch.tensor(lo), torch.tensor(hi), torch.tensor(scale)).numpy()
    np.testing.assert_allclose(got, ((hi - lo) / scale).max(1), rtol=1e-12)
    with pytest.raises(ValueError, match="std"):
        zscore_distance(torch.tensor(x), torch.tensor(mu), torch.zeros(4, dtype=torch.float64))


@pytest.fixture(scope="module")
def data():
    d = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=200, seed=0)
    x, y = d.x.numpy(), d.y.numpy()
    ep = d.episode_index.numpy()
    return [x[ep == e] for e in range(3)], [y[ep == e] for e in range(3)]


def _fit(name, data, **kw):
    xs, ys = data
    index = np.concatenate([np.full(len(a), i) for i, a in enumerate(xs[:2])])
    model = make_model(name, progress=False, **kw).fit(
        np.concatenate(xs[:2]), np.concatenate(ys[:2]), DT, index
    )
    return model


@pytest.fixture(scope="module")
def fuzzy(data):
    return _fit("gp_it2pfl", data, n_rules=3, gp_observations=48, gp_iterations=5)


@pytest.fixture(scope="module")
def network(data):
    return _fit("neural_network", data, max_epochs=20)


def _stream(predictor, x):
    predictor.reset()
    out = [predictor.step(row) for row in x]
    return (
        np.stack([o.y for o in out]),
        np.array([o.distance for o in out]),
        np.array([o.width for o in out]),
    )


@pytest.mark.parametrize("which", ["fuzzy", "network"])
def test_stream_equals_batch_prediction_and_scores(which, request, data):
    model = request.getfixturevalue(which)
    predictor = StreamingPredictor(model)
    x = data[0][2][:120]
    y, dist, width = _stream(predictor, x)
    kw = {"causal": True} if which == "fuzzy" else {}
    np.testing.assert_allclose(y, model.predict(x, DT, **kw).numpy(), rtol=0, atol=1e-10)
    d_batch, w_batch = predictor.scores(x)
    np.testing.assert_allclose(dist, d_batch, rtol=1e-12)
    if which == "fuzzy":
        np.testing.assert_allclose(width, w_batch, rtol=1e-9, atol=1e-12)
        assert np.all(width >= 0) and width.max() > 0
    else:
        assert np.isnan(width).all() and np.isnan(w_batch).all()


def test_exported_module_streams_like_the_eager_model(fuzzy, data, tmp_path):
    from torch_it2pf.export import export_model

    export_model(fuzzy, tmp_path / "m.pt")
    exported = StreamingPredictor(torch.jit.load(str(tmp_path / "m.pt")))
    eager = StreamingPredictor(fuzzy)
    assert exported.exported and exported.has_interval
    x = data[0][2][:100]
    for a, b in zip(_stream(exported, x), _stream(eager, x), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-10)


def test_calibrate_keeps_training_maxima(fuzzy, data):
    predictor = StreamingPredictor(fuzzy)
    cal = calibrate(predictor, data[0][:2])
    d0, w0 = predictor.scores(data[0][0])
    d1, w1 = predictor.scores(data[0][1])
    assert cal.max_distance == max(d0.max(), d1.max())
    assert cal.max_width == max(w0.max(), w1.max())
    assert cal.n_samples == len(d0) + len(d1)
    assert cal.thresholds(1.5, 2.0) == (1.5 * cal.max_distance, 2.0 * cal.max_width)
    with pytest.raises(ValueError, match="at least one"):
        calibrate(predictor, [])


def _assistant(model, data, factor=1.5):
    predictor = StreamingPredictor(model)
    cal = calibrate(predictor, data[0][:2])
    signals = SignalMap("leader_target", (0, 1, 2), (0, 1, 2), 3)
    lo, hi = np.full(3, -50.0), np.full(3, 50.0)
    limits = cal.thresholds(factor, 2.0)
    layer = SafetyLayer(SafetyConfig(max_speed=1e3, max_accel=1e6), lo, hi, DT, *limits)
    return Assistant(predictor, signals, layer)


@pytest.mark.parametrize("which", ["fuzzy", "network"])
def test_safety_holds_out_of_distribution_and_passes_normal_input(which, request, data):
    assistant = _assistant(request.getfixturevalue(which), data)
    x = data[0][2]
    assistant.reset({"follower_pose": data[1][2][0]})
    for row in x[:150]:  # a held-out episode of the same kind: never held, never altered
        out = assistant(row, {})
        assert assistant.safety.active == ()
        assert np.array_equal(out, assistant.raw_target)
    last = out
    std = x.std(0)
    for k in range(30):  # the leader leaves the training range: +10 std in every axis
        out = assistant(x[149] + 10 * std * (1 + 0.01 * k), {})
        assert assistant.safety.active == ("ood_hold",)
        np.testing.assert_allclose(out, last, rtol=0, atol=1e-12)  # held at the last safe one
    assert assistant.safety.counts["ood_hold"] == 30
    assert not np.allclose(assistant.raw_target, last, atol=1e-3)  # the model went elsewhere


def test_uncertainty_hold_uses_the_interval(fuzzy, data):
    assistant = _assistant(fuzzy, data, factor=math.inf)  # distance test off
    assistant.safety.max_width = 1e-6  # any interval is too wide
    assistant.reset({"follower_pose": data[1][2][0]})
    for row in data[0][2][:5]:
        assistant(row, {})
    assert assistant.safety.counts["uncertainty_hold"] == 5


def test_predictor_rejects_bad_input(fuzzy):
    predictor = StreamingPredictor(fuzzy)
    with pytest.raises(RuntimeError, match="reset"):
        predictor.step(np.zeros(3))
    predictor.reset()
    with pytest.raises(ValueError, match="shape"):
        predictor.step(np.zeros(4))
    # a non-finite sample is not an error: it yields NaN for the safety layer to hold
    assert np.isnan(predictor.step(np.array([0.0, np.nan, 0.0])).y).all()
    with pytest.raises(ValueError, match="shape"):
        predictor.scores(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="GPIT2PFL"):
        StreamingPredictor(torch.nn.Linear(3, 3))
