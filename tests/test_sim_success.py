"""Success detectors of the four tasks, both ways, on objects put into (or next to) the goal."""

import mujoco
import numpy as np
import pytest

from torch_it2pf.sim import make_env


def _settle(env, frames=40):
    obs = env.observation()
    lead, foll = obs["leader_pose"].copy(), obs["follower_pose"].copy()
    for _ in range(frames):
        env.step(lead, foll)
    return env.success()


def _put(env, pos, yaw=0.0):
    env.task.set_object(env.data, np.asarray(pos, dtype=np.float64), yaw)
    mujoco.mj_forward(env.model, env.data)


@pytest.mark.parametrize("seed", [0, 1])
def test_ball_in_basin(seed):
    env = make_env("ball", seed)
    env.reset()
    assert not _settle(env)  # on its pedestal
    _put(env, env.layout()["basin"] + [0.02, -0.03, 0.1])
    assert _settle(env, 80)
    _put(env, env.layout()["basin"] + [0.0, 0.2, 0.07])  # beside the basin
    assert not _settle(env, 80)


def test_block_must_visit_left_area_then_return():
    env = make_env("block", 0)
    env.reset()
    layout = env.layout()
    assert not _settle(env)  # in the start area but has not been to the other one
    _put(env, layout["area_right"] + [0.0, 0.0, 0.075], 0.1)
    assert not _settle(env)
    _put(env, layout["area_left"] + [0.01, 0.0, 0.075])
    assert not _settle(env) and env.task.visited_left
    _put(env, layout["area_right"] + [0.0, 0.01, 0.075])
    assert _settle(env)
    _put(env, layout["area_right"] + [0.0, 0.0, 0.2])  # above the area, not resting on it
    assert not env.task.success(env.data)
    env.reset()
    assert not env.task.visited_left  # reset clears the history


def test_conveyor_block_in_target_area():
    env = make_env("conveyor", 0)
    env.reset()
    assert not _settle(env)  # riding the belt
    _put(env, env.layout()["target_area"] + [0.01, -0.01, 0.075])
    assert _settle(env)
    _put(env, env.layout()["target_area"] + [0.0, 0.2, 0.075])
    assert not _settle(env)


def test_ring_on_target_peg_only():
    env = make_env("peg_transfer", 3)
    env.reset()
    layout = env.layout()
    assert not _settle(env)  # on the start peg
    _put(env, layout["target_peg"] + [0.004, -0.003, 0.0085], 0.2)
    assert _settle(env)
    others = [env.task.peg_position(g) for g in env.task._right if g != env.task.target_peg]
    _put(env, others[0] + [0.0, 0.0, 0.0085])
    assert not _settle(env)
