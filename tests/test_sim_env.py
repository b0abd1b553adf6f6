"""Environment API, short episodes of every task, and success detection both ways."""

import os
import subprocess
import sys

import numpy as np
import pytest

from torch_it2pf.sim import TASKS, make_env, make_operator, record_episode

TARGET_DIMS = {"ball": 3, "block": 3, "conveyor": 3, "peg_transfer": 5}


@pytest.fixture(scope="module", params=TASKS)
def env(request):
    return make_env(request.param, seed=0)


def test_make_env_rejects_unknown_task():
    with pytest.raises(ValueError, match="ball, block, conveyor, peg_transfer"):
        make_env("juggling")


def test_api_names_dims_and_bad_targets(env):
    obs = env.reset()
    dim = TARGET_DIMS[env.task_name]
    assert len(env.target_names["leader"]) == len(env.target_names["follower"]) == dim
    assert obs["leader_pose"].shape == obs["follower_pose"].shape == (dim,)
    assert obs["joint_pos"].shape == (len(env.state_names),)
    assert env.state_names[0].startswith("leader_") and env.state_names[-1].startswith("follower_")
    assert obs["object_pose"].shape == (7,) and obs["object_velocity"].shape == (6,)
    for role in ("leader", "follower"):
        low, high = env.workspace[role]
        assert low.shape == high.shape == (dim,) and np.all(low < high)
        assert np.all(obs[f"{role}_pose"] >= low) and np.all(obs[f"{role}_pose"] <= high)
    good = obs["follower_pose"]
    with pytest.raises(ValueError, match=r"leader_target must have shape"):
        env.step(np.zeros(dim + 1), good)
    with pytest.raises(ValueError, match="NaN"):
        env.step(obs["leader_pose"], np.full(dim, np.nan))
    far = obs["leader_pose"] + 10.0
    env.step(far, good)  # out-of-workspace targets are clipped, not followed
    np.testing.assert_array_equal(env.last_targets[0], np.minimum(far, env.workspace["leader"][1]))


RENDER = """
import numpy as np
from torch_it2pf.sim import TASKS, make_env
for task in TASKS:
    env = make_env(task, 0)
    env.reset()
    for camera in ("overview", "side"):
        img = env.render(camera, 64, 48)
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 5, task
print("rendered")
"""


def test_offscreen_rendering_with_egl():
    # In a subprocess: without MUJOCO_GL=egl a headless GL context aborts the interpreter.
    env = dict(os.environ, MUJOCO_GL="egl")
    out = subprocess.run(
        [sys.executable, "-c", RENDER], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0 and "rendered" in out.stdout, out.stderr[-2000:]


def test_short_episode_runs_and_tracks(env):
    episode = record_episode(env, make_operator(env, seed=0), max_frames=80)
    assert len(episode) == 80
    dim = TARGET_DIMS[env.task_name]
    assert episode.leader_target.shape == episode.leader_pose.shape == (80, dim)
    assert episode.joint_pos.shape == (80, len(env.state_names))
    assert not episode.succeeded and not episode.success.any()
    # the limbs follow their (slowly moving) targets within a few millimetres
    assert episode.tracking_error() < 0.01
    for role in ("leader", "follower"):
        low, high = env.workspace[role]
        targets = getattr(episode, f"{role}_target")
        assert np.all(targets >= low) and np.all(targets <= high)


def _held_still(env, seed):
    """The scripted leader with the follower kept at its start pose: the task cannot succeed."""
    operator = make_operator(env, seed)
    obs = env.reset()
    operator.reset(obs, env.layout())
    still = obs["follower_pose"].copy()
    while not operator.done:
        leader, _ = operator(obs)
        obs = env.step(leader, still)
    return env.success()


def test_full_episode_succeeds_and_follower_held_still_fails():
    # Full successful episodes of every task are the shipped datasets (tests/test_recording.py
    # checks their last frames and that recording is deterministic); here the cheapest one.
    env = make_env("ball", seed=0)
    episode = record_episode(env, make_operator(env, seed=0))
    assert episode.succeeded and len(episode) >= 1000
    first = int(np.argmax(episode.success))
    # reached only late in the script (after the carry) and stable at its end
    assert first > len(episode) // 2 and episode.success[-50:].all()
    assert not _held_still(make_env("ball", seed=0), seed=0)


def test_peg_transfer_fails_without_the_assistant():
    assert not _held_still(make_env("peg_transfer", seed=0), seed=0)
