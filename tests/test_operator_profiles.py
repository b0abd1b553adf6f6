"""Operator profiles of the scripted operators: nominal reproduces the shipped datasets, the
other profiles change timing, path, placement and noise as documented, ``--profile`` records."""

from pathlib import Path

import numpy as np
import pytest

from torch_it2pf.cli.record import main as record_main
from torch_it2pf.data.recording import record_columns
from torch_it2pf.data.source import LeRobotSource
from torch_it2pf.sim import make_env
from torch_it2pf.sim.operators import (
    PLANNERS,
    PROFILES,
    LimbNoise,
    OperatorProfile,
    Phase,
    Plan,
    apply_profile,
    get_profile,
)

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
SHIPPED = {
    "ball": "hand_foot_ball",
    "block": "hand_foot_block",
    "conveyor": "hand_foot_conveyor",
    "peg_transfer": "peg_transfer",
}
FRAMES = 300


@pytest.mark.parametrize("task", sorted(SHIPPED))
def test_nominal_profile_records_the_shipped_episode_bit_for_bit(task):
    """Episode 0 of each shipped dataset (``--seed 0``) again, first 300 frames."""
    columns, episode, _, _ = record_columns(task, "nominal", seed=0, max_frames=FRAMES)
    source = LeRobotSource(DATASETS / SHIPPED[task])
    shipped = source.read(sorted(columns))
    assert np.all(episode == 0) and len(episode) == FRAMES
    for key, value in columns.items():
        np.testing.assert_array_equal(value, shipped[key][:FRAMES].reshape(value.shape), key)


def test_profiles_are_deterministic_and_differ():
    a, _, _, _ = record_columns("ball", "brisk", seed=3, max_frames=200)
    b, _, _, _ = record_columns("ball", "brisk", seed=3, max_frames=200)
    c, _, _, _ = record_columns("ball", "nominal", seed=3, max_frames=200)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["action"], c["action"])


def test_apply_profile_scales_timing_lags_and_noise():
    noise = LimbNoise(tremor=np.full(3, 0.002), sensor=np.full(3, 0.001))
    target = np.ones(3)
    plan = Plan(
        (Phase(1.0), Phase(2.0, leader=target), Phase(0.4, until=lambda obs: True)),
        lags=(0.08, 0.03),
        noise=(noise, noise),
    )
    profile = OperatorProfile(speed=2.0, pause=3.0, lag=0.5, tremor=2.0, noise=4.0)
    out = apply_profile(plan, profile)
    assert [p.duration for p in out.phases] == [1.5, 1.0, 0.2]  # hold x pause / speed
    assert out.phases[1].leader is target and out.lags == (0.04, 0.015)
    np.testing.assert_allclose(out.noise[0].tremor, 0.004)
    np.testing.assert_allclose(out.noise[1].sensor, 0.004)
    same = apply_profile(plan, PROFILES["nominal"])
    assert [p.duration for p in same.phases] == [1.0, 2.0, 0.4] and same.lags == plan.lags


def _plan(task: str, profile: OperatorProfile) -> Plan:
    env = make_env(task, 0)
    obs = env.reset()
    return PLANNERS[task](obs, env.layout(), np.random.default_rng(7), profile)


@pytest.mark.parametrize(("task", "holds"), [("ball", 2), ("block", 4), ("peg_transfer", 3)])
def test_hesitation_inserts_holds_and_side_moves_the_approach(task, holds):
    nominal = _plan(task, PROFILES["nominal"])
    hesitant = _plan(task, OperatorProfile(hesitation=0.5))
    assert len(hesitant.phases) == len(nominal.phases) + holds
    if task == "ball":  # phase 1: approach above the ball; 4 cm further along x at side = 1
        side = _plan(task, OperatorProfile(side=1.0, height=2.0)).phases[1]
        shift = side.leader - nominal.phases[1].leader
        above = nominal.phases[1].leader[2] - nominal.phases[2].leader[2]
        np.testing.assert_allclose(shift[:2], [0.04, 0.0], atol=1e-12)
        assert shift[2] > 0.09 and above > 0.09  # the approach height doubled (0.1-0.14 m)


def test_profile_validation():
    assert len(PROFILES) >= 3 and PROFILES["nominal"] == OperatorProfile()
    assert get_profile("brisk") is PROFILES["brisk"]
    with pytest.raises(ValueError, match="nominal, brisk, cautious"):
        get_profile("sloppy")
    with pytest.raises(ValueError, match="speed must be positive"):
        OperatorProfile(speed=0.0)
    with pytest.raises(ValueError, match=r"side must be in \[-1, 1\]"):
        OperatorProfile(side=2.0)
    with pytest.raises(ValueError, match="tremor must be >= 0"):
        OperatorProfile(tremor=-1.0)


def test_record_cli_profile(tmp_path, capsys):
    root = tmp_path / "brisk"
    argv = ["--task", "ball", "--episodes", "1", "--max-frames", "50", "--seed", "3"]
    assert record_main([*argv, "--profile", "brisk", "--root", str(root)]) == 0
    assert "Operator profile: brisk (speed 1.3," in (root / "README.md").read_text()
    columns, _, _, _ = record_columns("ball", "brisk", seed=3, max_frames=50)
    recorded = LeRobotSource(root).read(["action"])["action"]
    np.testing.assert_array_equal(recorded, columns["action"])
    with pytest.raises(SystemExit):
        record_main([*argv, "--profile", "cautious", "--interactive", "--no-save"])
    assert "--profile sets the scripted operator" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        record_main([*argv, "--profile", "sloppy", "--no-save"])
