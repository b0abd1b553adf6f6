"""Issue 14 items 5-6: frames render with no display and no MUJOCO_GL set by hand, and a NaN
or missing leader sample is held by the safety layer while the episode goes on."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torch_it2pf.assist import Assistant, SafetyConfig, StreamingPredictor, run_episode
from torch_it2pf.registry import make_model
from torch_it2pf.sim import CONTROL_DT, make_env, make_operator, record_episode

STEPS = 80
GAP = range(30, 40)  # control steps whose leader sample is lost


def test_assist_frames_without_display_or_mujoco_gl(tmp_path):
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")
    }
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch_it2pf.cli.assist",
            "--task",
            "ball",
            "--reference",
            "--episodes",
            "1",
            "--max-steps",
            "20",
            "--frames",
            str(tmp_path),
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    png = Path(tmp_path) / "assist_ball_seed1000.png"
    assert png.read_bytes()[:4] == b"\x89PNG"
    import matplotlib.image

    image = matplotlib.image.imread(png)
    assert image.std() > 0.05  # a rendered scene, not a blank canvas


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ({}, "egl"),  # headless: chosen before mujoco is imported
        ({"DISPLAY": ":0"}, "None"),  # a display: MuJoCo's own default
        ({"MUJOCO_GL": "osmesa"}, "osmesa"),  # the user's choice is kept
    ],
)
def test_backend_choice(extra, expected):
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")
    }
    code = "import os, torch_it2pf.sim; print(os.environ.get('MUJOCO_GL'))"
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**env, **extra},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.stdout.strip() == expected, out.stderr


@pytest.fixture(scope="module")
def model():
    env = make_env("ball", 0)
    rec = record_episode(env, make_operator(env, 0), max_frames=STEPS)
    m = make_model("linear_tsk", n_rules=2)
    m.fit(rec.leader_target, rec.follower_target, CONTROL_DT)
    m.metadata = {
        "input_features": ["action"],
        "input_names": ["leader_x", "leader_y", "leader_z"],
        "output_features": ["action"],
        "output_names": ["follower_x", "follower_y", "follower_z"],
    }
    return m


class _DroppingAssistant(Assistant):
    """Loses the leader sample on the steps of ``GAP`` (NaN on odd steps, missing on even)."""

    def __call__(self, leader_target, obs):
        step = round(float(obs["time"]) / CONTROL_DT)
        if step in GAP:
            leader_target = np.full_like(leader_target, np.nan) if step % 2 else None
        return super().__call__(leader_target, obs)


def test_nan_or_missing_leader_sample_is_held_and_the_episode_continues(model):
    env = make_env("ball", 0)
    predictor = StreamingPredictor(model)
    assistant = _DroppingAssistant.build(predictor, env, SafetyConfig())
    episode = run_episode(env, make_operator(env, 0), assistant, max_steps=STEPS)
    assert len(episode) == STEPS and np.isfinite(episode.follower_command).all()
    held = episode.interventions[:, 0]  # nonfinite_hold
    steps = np.arange(STEPS)
    assert held[list(GAP)].all() and not held[~np.isin(steps, list(GAP))].any()
    assert assistant.safety.counts["nonfinite_hold"] == len(GAP)
    # while held, the command moves no faster than the safety layer allows and decelerates
    speed = np.linalg.norm(np.diff(episode.follower_command, axis=0), axis=1) / CONTROL_DT
    assert (speed[GAP.start : GAP.stop - 1] <= SafetyConfig().max_speed + 1e-9).all()
    # after the gap the stream resumes: the model's input is the leader again
    after = predictor.step(episode.leader_target[-1])
    assert np.isfinite(after.y).all()


def test_streaming_predictor_does_not_advance_on_a_lost_sample(model):
    x = np.array([[0.5, -0.2, 0.3], [0.51, -0.21, 0.31], [0.52, -0.2, 0.33]])
    clean, gappy = StreamingPredictor(model), StreamingPredictor(model)
    clean.reset()
    gappy.reset()
    expected = [clean.step(row).y for row in x]
    got = [
        gappy.step(x[0]).y,
        gappy.step(np.array([np.nan, 0, 0])).y,
        gappy.step(None).y,
        gappy.step(x[1]).y,
        gappy.step(x[2]).y,
    ]
    assert np.isnan(got[1]).all() and np.isnan(got[2]).all()
    np.testing.assert_array_equal(np.stack([got[0], got[3], got[4]]), np.stack(expected))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        gappy.step(np.zeros(4))
