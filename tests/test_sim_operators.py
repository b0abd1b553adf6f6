"""Scripted-operator machinery: minimum jerk, tremor, plan playback, reproducibility."""

import numpy as np
import pytest

from torch_it2pf.sim.operators import (
    LimbNoise,
    Phase,
    Plan,
    PlanOperator,
    ScriptedOperator,
    Tremor,
    min_jerk,
)

QUIET = LimbNoise(tremor=np.zeros(3), sensor=np.zeros(3))


def test_min_jerk_closed_form_and_boundary_derivatives():
    s = np.linspace(0, 1, 101)
    np.testing.assert_allclose(min_jerk(s), 10 * s**3 - 15 * s**4 + 6 * s**5, atol=1e-15)
    assert min_jerk(-0.5) == 0.0 and min_jerk(1.5) == 1.0
    h = 1e-4
    for at in (0.0, 1.0):  # zero velocity and acceleration at both ends (finite differences)
        vel = (min_jerk(at + h) - min_jerk(at - h)) / (2 * h)
        acc = (min_jerk(at + h) - 2 * min_jerk(at) + min_jerk(at - h)) / h**2
        assert abs(vel) < 1e-6 and abs(acc) < 1e-2
    np.testing.assert_allclose(min_jerk(s) + min_jerk(1 - s), 1.0, atol=1e-15)  # symmetry


def test_tremor_rms_and_band():
    rms = np.array([0.002, 0.001, 0.0005])
    tremor = Tremor(np.random.default_rng(0), rms)
    t = np.arange(0, 200.0, 0.002)
    x = np.stack([tremor(ti) for ti in t[::10]])  # 50 Hz sampling of a 200 s record
    np.testing.assert_allclose(np.sqrt((x**2).mean(0)), rms, rtol=0.1)
    y = np.stack([tremor(ti)[0] for ti in t[:20000]])  # 500 Hz for the spectrum (40 s)
    power = np.abs(np.fft.rfft(y)) ** 2
    freq = np.fft.rfftfreq(y.size, 0.002)
    assert np.sum(power[(freq >= 7.5) & (freq <= 12.5)]) > 0.95 * np.sum(power)
    again = Tremor(np.random.default_rng(0), rms)
    np.testing.assert_array_equal(again(1.234), tremor(1.234))


def test_plan_playback_is_minimum_jerk_with_delays_and_until():
    a, b, c = np.zeros(3), np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.2, 0.0])
    flag = {"go": False}
    plan = Plan(
        phases=(
            Phase(1.0, leader=b, follower=b, sync=True),
            Phase(0.5, until=lambda obs: flag["go"]),
            Phase(2.0, leader=c, follower=lambda obs, start: start + [0, 0, 0.3]),
        ),
        lags=(0.0, 0.2),
        noise=(QUIET, QUIET),
    )
    op = PlanOperator(plan, (a, a), np.random.default_rng(0), dt=0.01)
    delay = op._delays[1][2]
    assert op._delays[1][0] == 0.0 and 0.0 <= delay <= 0.2  # sync phase: no delay
    out = []
    for k in range(800):
        if k == 300:
            flag["go"] = True
        out.append(op(None))
        if op.done:
            break
    lead, foll = (np.array(x) for x in zip(*out, strict=True))
    t = np.arange(len(out)) * 0.01
    first = t <= 1.0
    np.testing.assert_allclose(lead[first], min_jerk(t[first])[:, None] * b, atol=1e-12)
    np.testing.assert_allclose(foll[first], lead[first], atol=1e-12)
    # the wait ends at the first step with the flag set (t = 3.0), not at 1.5 s
    start = 3.0
    mid = (t > start + 0.1) & (t < start + 1.9)
    s = min_jerk((t[mid] - start) / 2.0)[:, None]
    np.testing.assert_allclose(lead[mid], b + s * (c - b), atol=1e-12)
    s_f = min_jerk((t[mid] - start - delay) / 2.0)[:, None]
    np.testing.assert_allclose(foll[mid], b + s_f * np.array([0, 0, 0.3]), atol=1e-12)
    assert op.done and t[-1] >= start + 2.0 + delay - 0.011


def test_phase_and_noise_validation():
    with pytest.raises(ValueError, match="positive"):
        Phase(0.0)
    with pytest.raises(ValueError, match="shape"):
        LimbNoise(tremor=np.zeros(3), sensor=np.zeros(5))
    with pytest.raises(ValueError, match="non-negative"):
        LimbNoise(tremor=-np.ones(3), sensor=np.zeros(3))
    with pytest.raises(ValueError, match="ball, block, conveyor, peg_transfer"):
        ScriptedOperator("juggling")
    with pytest.raises(RuntimeError, match="reset"):
        ScriptedOperator("ball")(None)
