"""Run one episode of an operator in an environment and keep every frame as NumPy arrays."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from torch_it2pf.sim.env import TeleopEnv, make_env
from torch_it2pf.sim.operators.scripted import ScriptedOperator, make_operator

__all__ = ["Episode", "record_episode", "record_seeded_episode"]


@dataclass
class Episode:
    """Frames of one episode; frame ``t`` holds the observation before command ``t``.

    Attributes:
        task: task name.
        joint_pos: ``(T, n_state)`` measured joints (``state_names``).
        leader_pose, follower_pose: ``(T, d)`` FK poses of the measured joints.
        leader_target, follower_target: ``(T, d)`` commanded targets (after workspace clipping).
        object_pose: ``(T, 7)`` object position and quaternion (wxyz).
        goal_pose: ``(T, 7)`` the task's goal landmark (see :mod:`torch_it2pf.sim.env`).
        success: ``(T,)`` task accomplished after command ``t``; the episode succeeded iff
            ``success[-1]``.
        leader_error, follower_error: ``(T,)`` distance (m) between the commanded position and
            the end-effector position reached at the end of that control period.
        leader_contact, follower_contact: ``(T,)`` the limb touched the object after command ``t``.
        state_names, target_names: component names.
    """

    task: str
    joint_pos: np.ndarray
    leader_pose: np.ndarray
    follower_pose: np.ndarray
    leader_target: np.ndarray
    follower_target: np.ndarray
    object_pose: np.ndarray
    goal_pose: np.ndarray
    success: np.ndarray
    leader_error: np.ndarray
    follower_error: np.ndarray
    leader_contact: np.ndarray
    follower_contact: np.ndarray
    state_names: tuple[str, ...] = field(default=())
    target_names: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.success.shape[0])

    @property
    def succeeded(self) -> bool:
        """Whether the last frame reports success."""
        return bool(len(self) and self.success[-1])

    def tracking_error(self, free_only: bool = False) -> float:
        """Mean commanded-vs-reached position error of both limbs (m).

        Args:
            free_only: only frames where the limb does not touch the object (squeezing commands
                the plates or jaws inside it on purpose).
        """
        errs = []
        for err, contact in (
            (self.leader_error, self.leader_contact),
            (self.follower_error, self.follower_contact),
        ):
            errs.append(err[~contact] if free_only else err)
        return float(np.concatenate(errs).mean())


def record_episode(
    env: TeleopEnv,
    operator: ScriptedOperator,
    max_frames: int | None = None,
    seed: int | None = None,
) -> Episode:
    """Reset ``env`` (re-seeded by ``seed`` if given) and ``operator``, run until the script ends.

    Args:
        env: the environment.
        operator: its operator (reset here with the first observation and the layout).
        max_frames: stop after this many frames even if the script is not over.
        seed: passed to ``env.reset``.
    """
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    obs = env.reset(seed)
    operator.reset(obs, env.layout())
    keys = ("joint_pos", "leader_pose", "follower_pose", "object_pose", "goal_pose")
    rows: dict[str, list] = {
        k: []
        for k in keys
        + (
            "leader_target",
            "follower_target",
            "success",
            "leader_error",
            "follower_error",
            "leader_contact",
            "follower_contact",
        )
    }
    while not operator.done and (max_frames is None or len(rows["success"]) < max_frames):
        leader, follower = operator(obs)
        nxt = env.step(leader, follower)
        for k in keys:
            rows[k].append(obs[k])
        lt, ft = env.last_targets
        rows["leader_target"].append(lt)
        rows["follower_target"].append(ft)
        rows["success"].append(env.success())
        rows["leader_error"].append(np.linalg.norm(lt[:3] - nxt["leader_pose"][:3]))
        rows["follower_error"].append(np.linalg.norm(ft[:3] - nxt["follower_pose"][:3]))
        contact = env.in_contact()
        rows["leader_contact"].append(contact[0])
        rows["follower_contact"].append(contact[1])
        obs = nxt
    arrays = {k: np.asarray(v) for k, v in rows.items()}
    arrays["success"] = arrays["success"].astype(bool)
    return Episode(
        task=env.task_name, state_names=env.state_names, target_names=env.target_names, **arrays
    )


def record_seeded_episode(task: str, seed: int, profile: str, max_frames: int | None) -> Episode:
    """One scripted episode of a fresh environment and operator both seeded ``seed``: it depends
    on nothing but its arguments, so independent episodes can run as parallel tasks
    (``it2pf-record --episode-seeds``)."""
    env = make_env(task, seed)
    try:
        return record_episode(env, make_operator(env, seed, profile), max_frames=max_frames)
    finally:
        env.close()
