"""Differential inverse kinematics on the pytorch-kinematics Jacobian (damped least squares).

One IK iteration per control period (100 Hz) warm-started from the measured joints is a resolved-
rate controller: ``q_cmd = q + J^+ e + (I - J^+ J) k (q_rest - q)``, with the damped least-squares
inverse ``J^+ = J^T (J J^T + lambda^2 I)^-1`` (Nakamura & Hanafusa 1986, Wampler 1986). The task
error ``e`` is clipped so that a target inside an object (the squeeze) or out of reach produces a
bounded joint command, and the result is clipped to the joint limits.

:class:`PoseIK` solves the 6-D task "position + orientation" of the end-effector site: for the
arms a commanded plate position with a fixed plate orientation (the plates face each other), the
redundant seventh joint resolved towards a rest posture; for the 6-joint laparoscopic tools a
commanded tip position with the jaws' neutral orientation turned by the commanded roll.
:class:`PositionIK` solves the 3-D position task alone on any float64 pytorch-kinematics serial
chain (a user's robot description, e.g. a 5- or 6-joint arm whose orientation is left free).
"""

from __future__ import annotations

import numpy as np
import torch

from torch_it2pf.sim.kinematics import LimbKinematics

__all__ = ["PoseIK", "PositionIK", "damped_pinv", "orientation_error"]


def damped_pinv(jac: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares inverse ``J^T (J J^T + lambda^2 I)^-1``.

    Args:
        jac: Jacobian, shape ``(m, dof)``.
        damping: ``lambda >= 0``.

    Returns:
        Shape ``(dof, m)``.
    """
    m = jac.shape[0]
    return jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(m), np.eye(m))


def orientation_error(rot: np.ndarray, rot_target: np.ndarray) -> np.ndarray:
    """Rotation error vector ``0.5 * sum_i r_i x r_i*`` (columns of the two rotation matrices).

    Equals ``sin(angle) * axis`` of ``rot_target @ rot.T``: exact direction, first-order magnitude.

    Args:
        rot: current rotation, shape ``(3, 3)``.
        rot_target: target rotation, shape ``(3, 3)``.

    Returns:
        Shape ``(3,)``, in the world frame.
    """
    return 0.5 * np.cross(rot.T, rot_target.T).sum(axis=0)


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


class PoseIK:
    """Position + orientation IK of one limb.

    Args:
        kin: the limb's kinematics.
        rot_target: default end-effector orientation, shape ``(3, 3)``.
        q_rest: rest posture for the null space, shape ``(dof,)``.
        damping: DLS damping ``lambda``.
        posture_gain: null-space gain ``k`` towards ``q_rest``.
        max_pos_err: clip on the position error norm (m), bounds the squeeze.
        max_rot_err: clip on the orientation error norm.
        margin: distance kept from the joint limits (rad).
    """

    def __init__(
        self,
        kin: LimbKinematics,
        rot_target: np.ndarray,
        q_rest: np.ndarray,
        damping: float = 0.03,
        posture_gain: float = 0.05,
        max_pos_err: float = 0.05,
        max_rot_err: float = 0.2,
        margin: float = 0.02,
    ) -> None:
        self.kin = kin
        self.rot_target = np.asarray(rot_target, dtype=np.float64)
        self.q_rest = np.asarray(q_rest, dtype=np.float64)
        self.damping, self.posture_gain = damping, posture_gain
        self.max_pos_err, self.max_rot_err = max_pos_err, max_rot_err
        self.low, self.high = kin.lower + margin, kin.upper - margin

    def step(
        self, q: np.ndarray, pos_target: np.ndarray, rot_target: np.ndarray | None = None
    ) -> np.ndarray:
        """One DLS iteration from ``q`` towards the target pose.

        Args:
            q: current joints, shape ``(dof,)``.
            pos_target: end-effector position target in the world frame, shape ``(3,)``.
            rot_target: orientation target, shape ``(3, 3)``; default ``self.rot_target``.

        Returns:
            Joint command, shape ``(dof,)``, within the joint limits.
        """
        jac, pos, rot = self.kin.jacobian(q)
        rot_target = self.rot_target if rot_target is None else rot_target
        err = np.concatenate(
            [
                _clip_norm(pos_target - pos, self.max_pos_err),
                _clip_norm(orientation_error(rot, rot_target), self.max_rot_err),
            ]
        )
        pinv = damped_pinv(jac, self.damping)
        null = np.eye(q.shape[0]) - pinv @ jac
        dq = pinv @ err + null @ (self.posture_gain * (self.q_rest - q))
        return np.clip(q + dq, self.low, self.high)

    def solve(
        self,
        q: np.ndarray,
        pos_target: np.ndarray,
        rot_target: np.ndarray | None = None,
        iters: int = 300,
        tol: float = 1e-9,
    ) -> np.ndarray:
        """Iterate :meth:`step` to convergence (used for initial postures, not in the loop)."""
        for _ in range(iters):
            q_new = self.step(q, pos_target, rot_target)
            if np.max(np.abs(q_new - q)) < tol:
                return q_new
            q = q_new
        return q


class PositionIK:
    """Position-only IK of a serial chain (one DLS iteration per call, as :class:`PoseIK`).

    Args:
        chain: float64 ``pytorch_kinematics.SerialChain`` (e.g. from
            :func:`torch_it2pf.sim.descriptions.load_serial_chain`).
        q_rest: rest posture for the null space, shape ``(dof,)``.
        damping, posture_gain, max_pos_err, margin: as :class:`PoseIK`.
    """

    def __init__(
        self,
        chain,
        q_rest: np.ndarray,
        damping: float = 0.03,
        posture_gain: float = 0.05,
        max_pos_err: float = 0.05,
        margin: float = 0.0,
    ) -> None:
        self.chain = chain
        self.q_rest = np.asarray(q_rest, dtype=np.float64)
        self.dof = len(chain.get_joint_parameter_names())
        if self.q_rest.shape != (self.dof,):
            raise ValueError(f"q_rest must have shape ({self.dof},), got {self.q_rest.shape}")
        low, high = (np.asarray(b, dtype=np.float64) for b in chain.get_joint_limits())
        self.low, self.high = low + margin, high - margin
        self.damping, self.posture_gain, self.max_pos_err = damping, posture_gain, max_pos_err

    def forward(self, q: np.ndarray) -> np.ndarray:
        """End position ``(3,)`` at joints ``q (dof,)``."""
        with torch.no_grad():
            mat = self.chain.forward_kinematics(torch.as_tensor(q, dtype=torch.float64)[None])
        return mat.get_matrix()[0, :3, 3].numpy()

    def step(self, q: np.ndarray, pos_target: np.ndarray) -> np.ndarray:
        """Joint command ``(dof,)`` within the limits, one iteration from ``q`` towards
        ``pos_target (3,)`` (root frame of the chain)."""
        q = np.asarray(q, dtype=np.float64)
        with torch.no_grad():
            jac, mat = self.chain.jacobian(torch.as_tensor(q)[None], ret_eef_pose=True)
        jac, pos = jac[0, :3].numpy(), mat[0, :3, 3].numpy()
        pinv = damped_pinv(jac, self.damping)
        null = np.eye(self.dof) - pinv @ jac
        dq = pinv @ _clip_norm(np.asarray(pos_target) - pos, self.max_pos_err) + null @ (
            self.posture_gain * (self.q_rest - q)
        )
        return np.clip(q + dq, self.low, self.high)
