"""A limb of a running scene: indices into MuJoCo, pytorch-kinematics chain, IK, feature names.

Arms are commanded by a plate position ``(x, y, z)`` (m, world frame) with a fixed orientation,
the plate facing the other arm; tools by ``(x, y, z, roll, theta)``: jaw-centre position (m), roll
of the jaws about their neutral approach axis (rad; the wrist keeps the jaws in their neutral
orientation turned by this roll) and jaw opening angle ``theta = jaw_a + jaw_b`` (rad, negative
squeezes). The measured pose has the same components, from pytorch-kinematics forward
kinematics of the measured joints (theta is the jaw joints' reading).
"""

from __future__ import annotations

import mujoco
import numpy as np

from torch_it2pf.sim.ik import PoseIK
from torch_it2pf.sim.kinematics import LimbKinematics
from torch_it2pf.sim.scene import LimbSpec, limb_mjcf

__all__ = ["ARM_SEEDS", "Limb", "PLATE_ROTATIONS"]

# Plate orientation (columns: plate x, y, z axes in the world); z is the outward plate normal.
# The left arm (+y) faces -y, the right arm (-y) faces +y.
PLATE_ROTATIONS = {
    "left_": np.column_stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
    "right_": np.column_stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
}
# Elbow-up postures with the plate sideways, used to seed IK and as the null-space rest posture.
ARM_SEEDS = {
    "left_": np.array([-0.07, 0.61, -0.44, -2.0, -1.84, 2.0, 1.11]),
    "right_": np.array([0.14, 0.6, 0.36, -2.0, 1.86, 1.97, -1.1]),
}
_TOOL_SEED = np.array([0.0, 0.0, 0.12, 0.0, 0.0, 0.0])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Limb:
    """Runtime view of one limb.

    Args:
        model: the compiled scene.
        spec: which limb.
    """

    def __init__(self, model: mujoco.MjModel, spec: LimbSpec) -> None:
        self.spec = spec
        self.kin = LimbKinematics(limb_mjcf(model, spec), spec.ee_site)
        joints = self.kin.joint_names + spec.jaw_joints
        jids = [model.joint(n).id for n in joints]
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in jids])
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in jids])
        by_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
        self.act_ids = np.array([by_joint[j] for j in jids])
        self.state_names = tuple(spec.role + "_" + n.removeprefix(spec.prefix) for n in joints)
        if spec.kind == "arm":
            self.target_names = ("x", "y", "z")
            self.ik = PoseIK(self.kin, PLATE_ROTATIONS[spec.prefix], ARM_SEEDS[spec.prefix])
        else:
            self.target_names = ("x", "y", "z", "roll", "theta")
            self.neutral = self.kin.forward(np.zeros(self.kin.dof))[1]
            self.ik = PoseIK(self.kin, self.neutral, _TOOL_SEED, posture_gain=0.0)

    @property
    def target_dim(self) -> int:
        """Length of a target (and of a measured pose) vector."""
        return len(self.target_names)

    def joint_pos(self, data: mujoco.MjData) -> np.ndarray:
        """Measured joint positions (chain joints, then jaws), shape ``(n_joints,)``."""
        return data.qpos[self.qpos_adr].copy()

    def pose(self, data: mujoco.MjData) -> np.ndarray:
        """Measured pose, shape ``(target_dim,)``: FK position (+ roll, theta for tools)."""
        q = data.qpos[self.qpos_adr]
        _, pos, rot = self.kin.jacobian(q[: self.kin.dof])  # primes the next IK step's Jacobian
        if self.spec.kind == "arm":
            return pos
        rel = self.neutral.T @ rot
        roll = np.arctan2(rel[1, 0], rel[0, 0])
        return np.concatenate([pos, [roll, q[-2] + q[-1]]])

    def _tool_rotation(self, roll: float) -> np.ndarray:
        return self.neutral @ _rot_z(roll)

    def joint_command(self, data: mujoco.MjData, target: np.ndarray) -> np.ndarray:
        """Actuator command for ``target``: one IK step warm-started at the measured joints."""
        q = data.qpos[self.qpos_adr[: self.kin.dof]]
        if self.spec.kind == "arm":
            return self.ik.step(q, target)
        q_cmd = self.ik.step(q, target[:3], self._tool_rotation(float(target[3])))
        half = 0.5 * float(target[4])
        return np.concatenate([q_cmd, [half, half]])

    def solve_posture(self, target: np.ndarray) -> np.ndarray:
        """Joint positions reaching ``target`` at rest (IK to convergence from the seed)."""
        if self.spec.kind == "arm":
            return self.ik.solve(ARM_SEEDS[self.spec.prefix], target, iters=500, tol=1e-8)
        q = self.ik.solve(_TOOL_SEED, target[:3], self._tool_rotation(float(target[3])))
        half = 0.5 * float(target[4])
        return np.concatenate([q, [half, half]])

    def place(self, data: mujoco.MjData, q: np.ndarray) -> None:
        """Put the limb at rest at joints ``q`` and hold it there."""
        data.qpos[self.qpos_adr] = q
        data.qvel[self.dof_adr] = 0.0
        data.ctrl[self.act_ids] = q
