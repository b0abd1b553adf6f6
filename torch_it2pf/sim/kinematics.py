"""Limb kinematics with pytorch-kinematics, built from the same MJCF that MuJoCo simulates.

Each limb (a Panda-like arm or a laparoscopic tool) gets a :class:`LimbKinematics`: a
``pytorch_kinematics.SerialChain`` from the world frame to the limb's end-effector site, built
with ``pk.build_chain_from_mjcf`` from a limb-only MJCF string (the limb attached at its mount pose
in the scene, so the chain's frame is the world frame and contains no free joint). Forward
kinematics and the geometric Jacobian are evaluated in float64; inputs and outputs are NumPy.
"""

from __future__ import annotations

import numpy as np
import pytorch_kinematics as pk
import torch

__all__ = ["LimbKinematics"]

# pytorch-kinematics 0.10 keys its joint-type map by ``mujoco.mjtJoint`` members but looks it up
# with the NumPy integer that recent mujoco releases return for ``joint.type[0]``, which no longer
# compares equal to the enum member (KeyError: np.int32(3)). Re-keying the map by plain ints fixes
# the lookup (docs/design.md, section 4); it is idempotent.
_JOINT_TYPES = {int(k): v for k, v in pk.mjcf.JOINT_TYPE_MAP.items()}
pk.mjcf.JOINT_TYPE_MAP.clear()
pk.mjcf.JOINT_TYPE_MAP.update(_JOINT_TYPES)


class LimbKinematics:
    """Forward kinematics and Jacobian of one serial limb.

    Args:
        mjcf: limb-only MJCF string (no free joints) whose world frame is the scene's world frame.
        ee_site: name of the end-effector site in ``mjcf`` (the chain ends there).

    Attributes:
        joint_names: names of the chain's joints, in the order of ``q``.
        lower, upper: joint limits, each of shape ``(dof,)``.
    """

    def __init__(self, mjcf: str, ee_site: str) -> None:
        chain = pk.build_chain_from_mjcf(mjcf)
        self.chain = pk.SerialChain(chain, ee_site).to(dtype=torch.float64)
        self.joint_names: tuple[str, ...] = tuple(self.chain.get_joint_parameter_names())
        low, high = self.chain.get_joint_limits()
        self.lower = np.asarray(low, dtype=np.float64)
        self.upper = np.asarray(high, dtype=np.float64)
        self._last: tuple[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    @property
    def dof(self) -> int:
        """Number of joints of the chain."""
        return len(self.joint_names)

    def _as_tensor(self, q: np.ndarray) -> tuple[torch.Tensor, tuple[int, ...]]:
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ValueError(f"q must have shape (*batch, {self.dof}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("q contains NaN or inf")
        batch = q.shape[:-1]
        return torch.from_numpy(q.reshape(-1, self.dof)), batch

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector pose in the world frame.

        Args:
            q: joint positions, shape ``(*batch, dof)``.

        Returns:
            ``(pos, rot)`` of shapes ``(*batch, 3)`` and ``(*batch, 3, 3)``.
        """
        th, batch = self._as_tensor(q)
        with torch.no_grad():
            mat = self.chain.forward_kinematics(th).get_matrix().numpy()
        return mat[:, :3, 3].reshape(*batch, 3), mat[:, :3, :3].reshape(*batch, 3, 3)

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geometric Jacobian (linear rows first) and end-effector pose, from one FK pass.

        The last unbatched result is kept: the environment asks for the pose of the measured
        joints after a control period and for the Jacobian at the same joints at the start of
        the next one, which then costs no second pass.

        Args:
            q: joint positions, shape ``(*batch, dof)``.

        Returns:
            ``(jac, pos, rot)`` of shapes ``(*batch, 6, dof)``, ``(*batch, 3)``, ``(*batch, 3, 3)``.
        """
        th, batch = self._as_tensor(q)
        key = th.numpy().tobytes() if not batch else None
        if key is not None and self._last is not None and self._last[0] == key:
            return tuple(a.copy() for a in self._last[1])
        with torch.no_grad():
            jac, mat = self.chain.jacobian(th, ret_eef_pose=True)
        jac, mat = jac.numpy(), mat.numpy()
        out = (
            jac.reshape(*batch, 6, self.dof),
            mat[:, :3, 3].reshape(*batch, 3),
            mat[:, :3, :3].reshape(*batch, 3, 3),
        )
        if key is not None:
            self._last = (key, tuple(a.copy() for a in out))
        return out
