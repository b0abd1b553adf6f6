"""Teleoperation environment: a MuJoCo scene whose two limbs follow end-effector targets.

``make_env(task, seed)`` builds a :class:`TeleopEnv`. Each :meth:`TeleopEnv.step` takes the
leader's and the follower's targets, turns each into joint commands with one damped-least-squares
IK iteration on the limb's pytorch-kinematics chain (warm-started at the measured joints), holds
them on the position actuators and advances one control period of ``CONTROL_DT = 0.01`` s
(100 Hz, paper Delta T) in ``n_substeps`` physics steps of 2 ms.

Observations are dicts of float64 NumPy arrays:

* ``"time"`` ``()`` s since the episode start;
* ``"joint_pos"`` ``(n_state,)`` measured joints, leader's then follower's (``state_names``);
* ``"leader_pose"``, ``"follower_pose"`` ``(target_dim,)`` end-effector pose from
  pytorch-kinematics forward kinematics of the measured joints (``target_names``);
* ``"object_pose"`` ``(7,)`` object position (m) and quaternion (wxyz);
* ``"object_velocity"`` ``(6,)`` object linear (m/s, world) and angular (rad/s, local) velocity;
* ``"goal_pose"`` ``(7,)`` the task's goal landmark (basin, the block's first destination area,
  the conveyor's target area, the target peg), position and an upright quaternion.

Closed-loop assistance replaces the scripted follower by a model; the scripted leader reacts to
the object only, never to the follower::

    env = make_env("ball", seed=0)
    operator = make_operator(env, seed=0)
    obs = env.reset()
    operator.reset(obs, env.layout())
    while not operator.done:
        leader, follower = operator(obs)   # follower = what the second limb would have done
        obs = env.step(leader, model(obs["leader_pose"]))
    print(env.success())
"""

from __future__ import annotations

import mujoco
import numpy as np

from torch_it2pf.sim.headless import require_renderer_backend
from torch_it2pf.sim.limb import Limb
from torch_it2pf.sim.scene import limbs_for, load_model
from torch_it2pf.sim.tasks import TASK_CLASSES
from torch_it2pf.sim.tasks.base import touching

__all__ = ["CONTROL_DT", "TASKS", "TeleopEnv", "make_env"]

TASKS = ("ball", "block", "conveyor", "peg_transfer")
CONTROL_DT = 0.01


def make_env(task: str, seed: int = 0) -> TeleopEnv:
    """Build the environment of ``task`` (one of :data:`TASKS`); ``seed`` seeds placements."""
    return TeleopEnv(task, seed)


class TeleopEnv:
    """Two-limb teleoperation scene.

    Args:
        task: one of :data:`TASKS`.
        seed: seed of the object-placement generator (advanced by every :meth:`reset`).
        settle_time: seconds of physics after placing objects, before time 0.

    Attributes:
        leader, follower: the two :class:`~torch_it2pf.sim.limb.Limb` objects.
        workspace: role -> ``(low, high)`` bounds of that limb's target; targets are clipped to it.
    """

    def __init__(self, task: str, seed: int = 0, settle_time: float = 0.3) -> None:
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
        self.task_name = task
        self.model = load_model(task)
        self.data = mujoco.MjData(self.model)
        self.n_substeps = round(CONTROL_DT / self.model.opt.timestep)
        self.leader, self.follower = (Limb(self.model, s) for s in limbs_for(task))
        self.task = TASK_CLASSES[task](self.model)
        self.workspace = self.task.workspace
        self.settle_time = settle_time
        self._rng = np.random.default_rng(seed)
        self._handles = [
            int(self.model.body(f"{r}_handle").mocapid[0]) for r in ("leader", "follower")
        ]
        self._renderer: mujoco.Renderer | None = None
        self.last_targets: tuple[np.ndarray, np.ndarray] | None = None
        obj = self.model.body("object").id
        self._object_geoms = frozenset(np.flatnonzero(self.model.geom_bodyid == obj).tolist())
        self._limb_geoms = [
            self._collision_geoms(limb.spec.prefix) for limb in (self.leader, self.follower)
        ]

    def _collision_geoms(self, prefix: str) -> frozenset[int]:
        m = self.model
        return frozenset(
            g
            for g in range(m.ngeom)
            if m.geom_contype[g] and m.body(int(m.geom_bodyid[g])).name.startswith(prefix)
        )

    @property
    def target_names(self) -> dict[str, tuple[str, ...]]:
        """Role -> component names of its target and pose vectors."""
        return {"leader": self.leader.target_names, "follower": self.follower.target_names}

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of ``obs["joint_pos"]``: ``leader_<joint>`` then ``follower_<joint>``."""
        return self.leader.state_names + self.follower.state_names

    def layout(self) -> dict[str, np.ndarray]:
        """Landmarks of the current episode (target areas, basin, pegs), world frame."""
        return self.task.layout()

    def reset(self, seed: int | None = None) -> dict[str, np.ndarray]:
        """Start an episode: draw the placement, put both limbs at home, let objects settle.

        Args:
            seed: if given, re-seeds the placement generator first.
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        mujoco.mj_resetData(self.model, self.data)
        self.task.reset(self.data, self._rng)
        home = self.task.home()
        for limb, target in zip((self.leader, self.follower), home, strict=True):
            limb.place(self.data, limb.solve_posture(target))
        self._show_targets(*home)
        mujoco.mj_forward(self.model, self.data)
        for _ in range(round(self.settle_time / self.model.opt.timestep)):
            mujoco.mj_step(self.model, self.data)
        self.data.time = 0.0
        return self.observation()

    def _check(self, target: np.ndarray, role: str) -> np.ndarray:
        limb = self.leader if role == "leader" else self.follower
        target = np.asarray(target, dtype=np.float64)
        if target.shape != (limb.target_dim,):
            raise ValueError(
                f"{role}_target must have shape ({limb.target_dim},) "
                f"{limb.target_names}, got {target.shape}"
            )
        if not np.all(np.isfinite(target)):
            raise ValueError(f"{role}_target contains NaN or inf: {target}")
        low, high = self.workspace[role]
        return np.clip(target, low, high)

    def _show_targets(self, leader_target: np.ndarray, follower_target: np.ndarray) -> None:
        for mocap, target in zip(self._handles, (leader_target, follower_target), strict=True):
            self.data.mocap_pos[mocap] = target[:3]

    def step(self, leader_target: np.ndarray, follower_target: np.ndarray) -> dict[str, np.ndarray]:
        """Command both limbs and advance one control period.

        Args:
            leader_target: shape ``(target_dim,)`` of the leader (``target_names["leader"]``).
            follower_target: same for the follower.

        Returns:
            The observation after the period.

        Raises:
            ValueError: on a wrong shape or a non-finite target.
        """
        lt, ft = self._check(leader_target, "leader"), self._check(follower_target, "follower")
        self.task.control(self.data)
        self.data.ctrl[self.leader.act_ids] = self.leader.joint_command(self.data, lt)
        self.data.ctrl[self.follower.act_ids] = self.follower.joint_command(self.data, ft)
        self._show_targets(lt, ft)
        self.last_targets = (lt, ft)
        for _ in range(self.n_substeps):
            mujoco.mj_step(self.model, self.data)
        self.task.update(self.data)
        return self.observation()

    def step_joints(self, joint_command: np.ndarray) -> dict[str, np.ndarray]:
        """Command every joint directly (no IK) and advance one control period.

        Args:
            joint_command: position targets of ``state_names``, shape ``(n_state,)``; clipped to
                the actuators' control ranges.

        Returns:
            The observation after the period.

        Raises:
            ValueError: on a wrong shape or a non-finite command.
        """
        q = np.asarray(joint_command, dtype=np.float64)
        ids = np.concatenate([self.leader.act_ids, self.follower.act_ids])
        if q.shape != ids.shape or not np.all(np.isfinite(q)):
            raise ValueError(
                f"joint_command must be finite with shape {ids.shape} "
                f"{self.state_names}, got {q.shape}"
            )
        self.task.control(self.data)
        low, high = self.model.actuator_ctrlrange[ids].T
        limited = self.model.actuator_ctrllimited[ids].astype(bool)
        self.data.ctrl[ids] = np.where(limited, np.clip(q, low, high), q)
        self.last_targets = None
        for _ in range(self.n_substeps):
            mujoco.mj_step(self.model, self.data)
        self.task.update(self.data)
        return self.observation()

    def observation(self) -> dict[str, np.ndarray]:
        """The current observation (see the module docstring)."""
        return {
            "time": np.array(self.data.time),
            "joint_pos": np.concatenate(
                [self.leader.joint_pos(self.data), self.follower.joint_pos(self.data)]
            ),
            "leader_pose": self.leader.pose(self.data),
            "follower_pose": self.follower.pose(self.data),
            "object_pose": self.task.object_pose(self.data),
            "object_velocity": self.task.object_velocity(self.data),
            "goal_pose": self.task.goal_pose(),
        }

    def in_contact(self) -> tuple[bool, bool]:
        """Whether the leader's / the follower's plate or jaws touch the object."""
        return tuple(touching(self.data, geoms, self._object_geoms) for geoms in self._limb_geoms)

    def success(self) -> bool:
        """Whether the task is accomplished now."""
        return self.task.success(self.data)

    def render(self, camera: str = "overview", width: int = 640, height: int = 480) -> np.ndarray:
        """Offscreen RGB image of shape ``(height, width, 3)``, uint8; works without a display
        (:mod:`torch_it2pf.sim.headless` picks EGL there)."""
        if self._renderer is None or (self._renderer.height, self._renderer.width) != (
            height,
            width,
        ):
            self.close()
            require_renderer_backend()
            self._renderer = mujoco.Renderer(self.model, height, width)
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render()

    def close(self) -> None:
        """Release the offscreen renderer, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
