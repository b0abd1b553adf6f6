"""Interactive teleoperation: mocap target handles and keyboard jaw state (no GUI code here).

Each scene has two mocap bodies, ``leader_handle`` and ``follower_handle``. In the MuJoCo viewer a
person double-clicks a handle and drags it with Ctrl + right mouse (translation) or Ctrl + left
mouse (rotation). :func:`handle_target` turns a handle into that limb's target: the handle
position is the end-effector position target; for the tools the handle's heading (rotation about
world z) is the roll and the jaw angle comes from :class:`JawKeys`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from torch_it2pf.sim.env import TeleopEnv

__all__ = ["KEYMAP", "JawKeys", "handle_target", "heading"]

# GLFW key codes (keypad): 7/4 open/close the leader's jaws, 9/6 the follower's, Enter or End
# finishes the episode.
KEYMAP = {327: ("leader", +1), 324: ("leader", -1), 329: ("follower", +1), 326: ("follower", -1)}
FINISH_KEYS = (335, 269)


def heading(quat: np.ndarray) -> float:
    """Rotation about world z (rad) of a wxyz quaternion: ``atan2`` of its rotated x axis."""
    w, x, y, z = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


@dataclass
class JawKeys:
    """Jaw angles driven by key presses, and the "episode finished" flag.

    Attributes:
        theta: role -> commanded jaw opening angle (rad).
        step: change per key press (rad).
        low, high: bounds of the jaw angle (rad).
        finished: a finish key was pressed.
    """

    theta: dict[str, float] = field(default_factory=lambda: {"leader": 0.3, "follower": 0.3})
    step: float = 0.1
    low: float = -0.4
    high: float = 1.2
    finished: bool = False

    def on_key(self, keycode: int) -> None:
        """Viewer key callback."""
        if keycode in FINISH_KEYS:
            self.finished = True
        elif keycode in KEYMAP:
            role, sign = KEYMAP[keycode]
            self.theta[role] = float(
                np.clip(self.theta[role] + sign * self.step, self.low, self.high)
            )


def handle_target(env: TeleopEnv, role: str, keys: JawKeys) -> np.ndarray:
    """The target of limb ``role`` given by its handle (and the jaw keys for tools).

    Args:
        env: the environment whose ``data.mocap_pos/quat`` the viewer edits.
        role: ``"leader"`` or ``"follower"``.
        keys: jaw state.

    Returns:
        Shape ``(3,)`` for arms, ``(5,)`` ``(x, y, z, roll, theta)`` for tools.
    """
    if role not in ("leader", "follower"):
        raise ValueError(f"role must be 'leader' or 'follower', got {role!r}")
    mocap = int(env.model.body(f"{role}_handle").mocapid[0])
    pos = env.data.mocap_pos[mocap].copy()
    limb = env.leader if role == "leader" else env.follower
    if limb.spec.kind == "arm":
        return pos
    return np.concatenate([pos, [heading(env.data.mocap_quat[mocap]), keys.theta[role]]])
