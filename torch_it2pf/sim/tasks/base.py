"""Task interface: object placement per episode, per-step bookkeeping, success detection."""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import numpy as np

__all__ = ["Task", "body_geoms", "in_box", "touching", "upright"]


def body_geoms(model: mujoco.MjModel, prefix: str, names: tuple[str, ...]) -> frozenset[int]:
    """Ids of the named geoms (``prefix + name``)."""
    return frozenset(model.geom(prefix + n).id for n in names)


def touching(data: mujoco.MjData, geoms_a: frozenset[int], geoms_b: frozenset[int]) -> bool:
    """Whether any active contact joins a geom of ``geoms_a`` and one of ``geoms_b``."""
    for i in range(data.ncon):
        g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
        if (g1 in geoms_a and g2 in geoms_b) or (g2 in geoms_a and g1 in geoms_b):
            return True
    return False


def in_box(point: np.ndarray, centre: np.ndarray, half: np.ndarray) -> bool:
    """Whether ``point`` lies in the axis-aligned box ``centre +- half`` (any common length)."""
    return bool(np.all(np.abs(np.asarray(point) - np.asarray(centre)) <= np.asarray(half)))


def upright(quat: np.ndarray, max_tilt: float) -> bool:
    """Whether the body z axis of ``quat`` (wxyz) is within ``max_tilt`` rad of vertical."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return bool(mat[8] >= np.cos(max_tilt))


class Task(ABC):
    """One task of a scene; the environment owns the model and calls these hooks.

    Subclasses set ``name`` and ``workspace`` (role -> ``(low, high)`` bounds of that limb's
    target vector) and implement the abstract hooks. The main movable object is the body
    ``"object"`` of the scene (free joint).

    Args:
        model: the compiled scene (the task may change static body positions per episode).
    """

    name: str
    workspace: dict[str, tuple[np.ndarray, np.ndarray]]
    #: the :meth:`layout` landmark that is the task's goal (:meth:`goal_pose`)
    goal: str

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.object_body = model.body("object").id
        self.object_qpos = int(model.jnt_qposadr[model.body_jntadr[self.object_body]])
        self.object_dof = int(model.jnt_dofadr[model.body_jntadr[self.object_body]])

    def object_pose(self, data: mujoco.MjData) -> np.ndarray:
        """Object position and quaternion (wxyz), shape ``(7,)``."""
        return data.qpos[self.object_qpos : self.object_qpos + 7].copy()

    def object_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """Object linear (world) and angular (local) velocity, shape ``(6,)``."""
        return data.qvel[self.object_dof : self.object_dof + 6].copy()

    def goal_pose(self) -> np.ndarray:
        """The goal landmark's position and an upright quaternion (wxyz), shape ``(7,)``."""
        return np.r_[self.layout()[self.goal][:3], 1.0, 0.0, 0.0, 0.0]

    def set_object(self, data: mujoco.MjData, pos: np.ndarray, yaw: float = 0.0) -> None:
        """Place the object at rest at ``pos`` turned by ``yaw`` about z."""
        data.qpos[self.object_qpos : self.object_qpos + 3] = pos
        data.qpos[self.object_qpos + 3 : self.object_qpos + 7] = [
            np.cos(yaw / 2),
            0.0,
            0.0,
            np.sin(yaw / 2),
        ]
        data.qvel[self.object_dof : self.object_dof + 6] = 0.0

    @abstractmethod
    def reset(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Draw this episode's object placement (and any task parameter) and place the objects."""

    @abstractmethod
    def layout(self) -> dict[str, np.ndarray]:
        """Task landmarks an operator can see (target areas, pegs, ...), world frame."""

    @abstractmethod
    def home(self) -> tuple[np.ndarray, np.ndarray]:
        """Initial ``(leader_target, follower_target)`` of the episode."""

    def control(self, data: mujoco.MjData) -> None:
        """Drive task actuators (e.g. the conveyor belt) before each control period."""
        return None

    def update(self, data: mujoco.MjData) -> None:
        """Bookkeeping after each control period (e.g. which areas the block has visited)."""
        return None

    @abstractmethod
    def success(self, data: mujoco.MjData) -> bool:
        """Whether the task is accomplished in the current state."""
