"""Safety layer: pass-through, workspace, acceleration/velocity limits (closed form), holds."""

import math

import numpy as np
import pytest

from torch_it2pf.assist import INTERVENTIONS, SafetyConfig, SafetyLayer

DT = 0.01


def _layer(dim=3, **kw):
    limits = {k: kw.pop(k) for k in ("max_distance", "max_width") if k in kw}
    cfg = SafetyConfig(position_dims=min(dim, 3), **kw)
    lower, upper = np.full(dim, -1.0), np.full(dim, 1.0)
    layer = SafetyLayer(cfg, lower, upper, DT, **limits)
    layer.reset(np.zeros(dim))
    return layer


def test_slow_motion_inside_limits_passes_through_bit_for_bit():
    layer = _layer(dim=5, max_distance=2.0, max_width=1.0)
    t = np.arange(500) * DT
    path = np.stack(
        [
            0.2 * np.sin(0.5 * t),
            0.1 * np.cos(0.7 * t) - 0.1,
            0.05 * t / 5,
            0.3 * np.sin(t),
            0.5 * np.sin(2 * t),
        ],
        axis=1,
    )
    for x in path:
        out = layer(x, distance=1.0, width=0.5)
        assert np.array_equal(out, x)
        assert layer.active == ()
    assert all(v == 0 for v in layer.counts.values())


def test_step_target_follows_closed_form_acceleration_then_velocity_ramp():
    a, v = 60.0, 1.0
    layer = _layer(max_accel=a, max_speed=v)
    target = np.array([0.9, 0.0, 0.0])
    xs = [layer(target)[0] for _ in range(10)]
    # From rest towards a far target: v_k = min(k a dt, v_max), x_k = dt * sum_{i<=k} v_i.
    speeds = np.minimum(np.arange(1, 11) * a * DT, v)
    np.testing.assert_allclose(xs, DT * np.cumsum(speeds), rtol=0, atol=1e-12)
    assert layer.counts["acceleration"] == 1  # only the first step is acceleration-bound
    assert layer.counts["velocity"] == 10  # every step asks for 90 m/s


def test_position_limit_is_on_the_norm_and_angles_per_component():
    layer = _layer(dim=5, max_accel=50.0, max_angular_accel=200.0)
    out = layer(np.array([0.5, 0.5, 0.0, 0.8, -0.8]))
    np.testing.assert_allclose(np.linalg.norm(out[:3]), 50.0 * DT * DT, rtol=1e-12)
    np.testing.assert_allclose(out[:2], out[0])  # direction kept
    np.testing.assert_allclose(out[3:], [200.0 * DT * DT, -200.0 * DT * DT], rtol=1e-12)


def test_workspace_clamp_counts_and_keeps_the_bound():
    layer = _layer()
    layer.reset(np.array([0.999, 0.0, 0.0]))
    out = layer(np.array([1.0005, 0.0, 0.0]))
    assert out[0] == 1.0
    assert layer.active == ("workspace",)
    assert layer.counts["workspace"] == 1


@pytest.mark.parametrize(
    "kind, kwargs, call",
    [
        ("ood_hold", {"max_distance": 2.0}, {"distance": 3.0}),
        ("uncertainty_hold", {"max_width": 0.5}, {"width": 0.6}),
    ],
)
def test_hold_keeps_the_last_safe_target(kind, kwargs, call):
    layer = _layer(**kwargs)
    start = layer(np.array([0.001, 0.0, 0.0]))
    held = layer(np.array([0.5, 0.5, 0.5]), **call)
    # at rest after a small move the hold brings the command back to rest: decelerate
    assert kind in layer.active
    assert np.linalg.norm(held - start) <= np.linalg.norm(start) + 1e-15
    assert layer.counts[kind] == 1
    normal = layer(held, distance=0.0, width=0.0)
    assert kind not in layer.active and np.isfinite(normal).all()


def test_hold_from_motion_decelerates_within_the_acceleration_limit():
    a = 60.0
    layer = _layer(max_accel=a, max_distance=1.0)
    for k in range(1, 40):  # cruise at 0.5 m/s in x
        layer(np.array([0.005 * k, 0.0, 0.0]))
    prev = layer(np.array([0.2, 0.0, 0.0]))
    speeds = []
    for _ in range(30):
        out = layer(np.array([0.9, 0.9, 0.9]), distance=5.0)
        speeds.append(np.linalg.norm(out - prev) / DT)
        prev = out
    assert layer.counts["ood_hold"] == 30
    assert speeds[-1] == 0.0
    assert np.all(np.diff(speeds) <= 1e-12)  # monotone slow-down
    assert np.all(np.abs(np.diff(speeds)) <= a * DT + 1e-9)


def test_nonfinite_prediction_is_held_not_raised():
    layer = _layer()
    out = layer(np.array([np.nan, 0.0, 0.0]))
    np.testing.assert_array_equal(out, np.zeros(3))
    assert layer.active == ("nonfinite_hold",)


def test_reset_zeroes_counts():
    layer = _layer(max_distance=1.0)
    layer(np.zeros(3), distance=2.0)
    layer.reset(np.zeros(3))
    assert layer.counts == dict.fromkeys(INTERVENTIONS, 0)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("max_speed", 0.0, "max_speed"),
        ("max_accel", math.inf, "max_accel"),
        ("max_angular_speed", -1.0, "max_angular_speed"),
        ("workspace_margin", -0.1, "margin"),
        ("ood_factor", 0.9, "ood_factor"),
        ("uncertainty_factor", 0.5, "uncertainty_factor"),
        ("position_dims", -1, "position_dims"),
    ],
)
def test_config_rejects_bad_values(field, value, match):
    with pytest.raises(ValueError, match=match):
        SafetyConfig(**{field: value})


def test_layer_argument_errors():
    cfg = SafetyConfig()
    with pytest.raises(ValueError, match="one shape"):
        SafetyLayer(cfg, np.zeros(3), np.ones(4), DT)
    with pytest.raises(ValueError, match="exceeds upper"):
        SafetyLayer(cfg, np.ones(3), np.zeros(3), DT)
    with pytest.raises(ValueError, match="dt"):
        SafetyLayer(cfg, np.zeros(3), np.ones(3), 0.0)
    with pytest.raises(ValueError, match="position_dims"):
        SafetyLayer(cfg, np.zeros(2), np.ones(2), DT)
    with pytest.raises(ValueError, match="max_distance"):
        SafetyLayer(cfg, np.zeros(3), np.ones(3), DT, max_distance=0.0)
    layer = SafetyLayer(cfg, np.zeros(3), np.ones(3), DT)
    with pytest.raises(RuntimeError, match="reset"):
        layer(np.zeros(3))
    with pytest.raises(ValueError, match="reset target"):
        layer.reset(np.zeros(2))
    layer.reset(np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        layer(np.zeros(4))
