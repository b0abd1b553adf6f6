"""Damped least-squares IK: closed forms, and round trips through forward kinematics."""

import numpy as np
import pytest

from torch_it2pf.sim.ik import PoseIK, damped_pinv, orientation_error
from torch_it2pf.sim.kinematics import LimbKinematics
from torch_it2pf.sim.limb import ARM_SEEDS
from torch_it2pf.sim.scene import limb_mjcf, limbs_for, load_model


def _rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_damped_pinv_tends_to_pseudo_inverse():
    jac = np.random.default_rng(0).normal(size=(6, 7))
    np.testing.assert_allclose(damped_pinv(jac, 0.0), np.linalg.pinv(jac), atol=1e-9)
    # lambda > 0: J^T (J J^T + l^2 I)^-1 == (J^T J + l^2 I)^-1 J^T
    lam = 0.3
    np.testing.assert_allclose(
        damped_pinv(jac, lam), np.linalg.solve(jac.T @ jac + lam**2 * np.eye(7), jac.T), atol=1e-10
    )


@pytest.mark.parametrize("angle", [0.0, 0.1, 1.0, 2.5])
def test_orientation_error_is_sine_times_axis(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    base = _rotation([1, 2, 3], 0.7)
    err = orientation_error(base, _rotation(axis, angle) @ base)
    np.testing.assert_allclose(err, np.sin(angle) * axis, atol=1e-12)


@pytest.fixture(scope="module")
def arm():
    model = load_model("block")
    spec = limbs_for("block")[1]
    return LimbKinematics(limb_mjcf(model, spec), spec.ee_site), spec


@pytest.mark.parametrize(("posture_gain", "tol"), [(0.0, 1e-7), (0.05, 1e-4)])
def test_pose_ik_recovers_reachable_poses(arm, posture_gain, tol):
    # Without the posture term DLS converges to the exact pose; with it, the damped null-space
    # projector leaks a little of the posture pull into the task (tens of micrometres).
    kin, spec = arm
    rng = np.random.default_rng(3)
    seed = ARM_SEEDS[spec.prefix]
    for _ in range(4):
        q_true = np.clip(seed + rng.uniform(-0.3, 0.3, kin.dof), kin.lower + 0.05, kin.upper - 0.05)
        pos, rot = kin.forward(q_true)
        ik = PoseIK(kin, rot, seed, posture_gain=posture_gain)
        q = ik.solve(seed, pos, iters=1500, tol=1e-11)
        p, r = kin.forward(q)
        np.testing.assert_allclose(p, pos, atol=tol)
        np.testing.assert_allclose(r, rot, atol=10 * tol)


def test_pose_ik_step_respects_limits_and_bounds_the_error(arm):
    kin, spec = arm
    seed = ARM_SEEDS[spec.prefix]
    pos, rot = kin.forward(seed)
    ik = PoseIK(kin, rot, seed, max_pos_err=0.01)
    far = pos + np.array([0.0, 0.0, 5.0])  # far out of reach
    q = seed
    for _ in range(100):
        q_new = ik.step(q, far)
        assert np.all(q_new >= ik.low - 1e-12) and np.all(q_new <= ik.high + 1e-12)
        # a clipped 1 cm error cannot move the plate by much more than 1 cm in one step
        assert np.linalg.norm(kin.forward(q_new)[0] - kin.forward(q)[0]) < 0.02
        q = q_new


@pytest.mark.parametrize("role", ["leader", "follower"])
def test_tool_posture_reaches_position_roll_and_jaw_angle(role):
    from torch_it2pf.sim import make_env

    env = make_env("peg_transfer", 0)
    limb = getattr(env, role)
    rng = np.random.default_rng(5)
    low, high = env.workspace[role]
    low, high = low + [0.03, 0.03, 0.02, 0.5, 0.3], high - [0.03, 0.03, 0.05, 0.5, 0.6]
    for _ in range(3):
        target = rng.uniform(low, high)
        limb.place(env.data, limb.solve_posture(target))
        np.testing.assert_allclose(limb.pose(env.data), target, atol=1e-6)
