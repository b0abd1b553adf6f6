"""Closed-loop episodes: the scripted operator drives the leader, a model (or the operator's own
second limb, the reference) drives the follower, in MuJoCo at 100 Hz.

The operator is called every step exactly as when recording (:func:`torch_it2pf.sim.
record_episode`), so it reacts to the object as it does there, and it still says what its second
limb would do now: that target is kept as the reference the assisted command is scored against.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from torch_it2pf.assist.assistant import Assistant
from torch_it2pf.assist.safety import INTERVENTIONS
from torch_it2pf.sim.env import CONTROL_DT, TeleopEnv
from torch_it2pf.sim.operators import ScriptedOperator

__all__ = ["AssistEpisode", "run_episode"]


@dataclass
class AssistEpisode:
    """Frames of one closed-loop episode; frame ``t`` is control step ``t``.

    Attributes:
        task: task name.
        assisted: whether a model drove the follower (False: the two-limb reference).
        leader_target: ``(T, d_l)`` leader commands (after the environment's clipping).
        follower_command: ``(T, d)`` follower commands actually sent (after safety, clipping).
        follower_reference: ``(T, d)`` what the operator's second limb would have commanded.
        success: ``(T,)`` task accomplished after step ``t``.
        distance, width: ``(T,)`` safety scores (NaN where not available or not assisted).
        interventions: ``(T, len(INTERVENTIONS))`` which safety kinds acted at step ``t``.
        contact: ``(T, 2)`` the leader / follower touched the object after step ``t``.
        object_pos: ``(T, 3)`` object position after step ``t``; ``object_z0`` its starting height.
        observations: the observation before each step (``run_episode(keep_observations=True)``,
            for :mod:`torch_it2pf.assist.dagger`), else empty.
        follower_names: names of the follower's target components.
        predicted_index: the components the model predicts (all of them for the reference).
        dt: control period (s).
    """

    task: str
    assisted: bool
    leader_target: np.ndarray
    follower_command: np.ndarray
    follower_reference: np.ndarray
    success: np.ndarray
    distance: np.ndarray
    width: np.ndarray
    interventions: np.ndarray
    contact: np.ndarray
    object_pos: np.ndarray
    object_z0: float
    observations: list[dict[str, np.ndarray]] = field(default_factory=list)
    follower_names: tuple[str, ...] = field(default=())
    predicted_index: tuple[int, ...] = field(default=())
    dt: float = CONTROL_DT

    def __len__(self) -> int:
        return int(self.success.shape[0])


def run_episode(
    env: TeleopEnv,
    operator: ScriptedOperator,
    assistant: Assistant | None = None,
    *,
    seed: int | None = None,
    max_steps: int | None = None,
    on_step: Callable[[TeleopEnv, int], None] | None = None,
    keep_observations: bool = False,
) -> AssistEpisode:
    """Run one episode until the operator's script ends (or ``max_steps``).

    Args:
        env: the environment (reset here, re-seeded by ``seed`` if given).
        operator: its scripted operator (reset here); only its leader command is used when
            ``assistant`` is given.
        assistant: the model-driven follower; None runs the two-limb reference.
        seed: passed to ``env.reset``.
        max_steps: cap on the number of control steps.
        on_step: called as ``on_step(env, t)`` after every step (frame capture).
        keep_observations: keep the observation before every step in the result.
    """
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    obs = env.reset(seed)
    operator.reset(obs, env.layout())
    if assistant is not None:
        assistant.reset(obs)
    low, high = env.workspace["follower"]
    rows: dict[str, list] = {
        k: []
        for k in (
            "leader",
            "command",
            "reference",
            "success",
            "distance",
            "width",
            "interventions",
            "contact",
            "object_pos",
        )
    }
    object_z0 = float(obs["object_pose"][2])
    observations = []
    while not operator.done and (max_steps is None or len(rows["success"]) < max_steps):
        leader, reference = operator(obs)
        follower = reference if assistant is None else assistant(leader, obs)
        if keep_observations:
            observations.append(obs)
        obs = env.step(leader, follower)
        lt, ft = env.last_targets
        rows["leader"].append(lt)
        rows["command"].append(ft)
        rows["reference"].append(np.clip(reference, low, high))
        rows["success"].append(env.success())
        rows["contact"].append(env.in_contact())
        rows["object_pos"].append(obs["object_pose"][:3])
        last = None if assistant is None else assistant.last
        rows["distance"].append(np.nan if last is None else last.distance)
        rows["width"].append(np.nan if last is None else last.width)
        active = () if assistant is None or assistant.safety is None else assistant.safety.active
        rows["interventions"].append([kind in active for kind in INTERVENTIONS])
        if on_step is not None:
            on_step(env, len(rows["success"]) - 1)
    names = env.target_names["follower"]
    index = tuple(range(len(names))) if assistant is None else assistant.signals.output_index
    d, k = len(names), len(INTERVENTIONS)
    return AssistEpisode(
        task=env.task_name,
        assisted=assistant is not None,
        leader_target=np.asarray(rows["leader"]).reshape(-1, len(env.target_names["leader"])),
        follower_command=np.asarray(rows["command"]).reshape(-1, d),
        follower_reference=np.asarray(rows["reference"]).reshape(-1, d),
        success=np.asarray(rows["success"], dtype=bool),
        distance=np.asarray(rows["distance"], dtype=np.float64),
        width=np.asarray(rows["width"], dtype=np.float64),
        interventions=np.asarray(rows["interventions"], dtype=bool).reshape(-1, k),
        contact=np.asarray(rows["contact"], dtype=bool).reshape(-1, 2),
        object_pos=np.asarray(rows["object_pos"], dtype=np.float64).reshape(-1, 3),
        object_z0=object_z0,
        observations=observations,
        follower_names=tuple(names),
        predicted_index=tuple(index),
    )
