"""Seeded scripted operators of the four tasks (stand-ins for a human at the two interfaces)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from torch_it2pf.sim.env import CONTROL_DT, TeleopEnv
from torch_it2pf.sim.operators.base import Obs, Plan, PlanOperator
from torch_it2pf.sim.operators.hand_foot import ball_plan, block_plan, conveyor_plan
from torch_it2pf.sim.operators.peg_transfer import peg_transfer_plan
from torch_it2pf.sim.operators.profiles import OperatorProfile, apply_profile, get_profile

__all__ = ["PLANNERS", "ScriptedOperator", "make_operator"]

Planner = Callable[[Obs, dict[str, np.ndarray], np.random.Generator, OperatorProfile], Plan]
PLANNERS: dict[str, Planner] = {
    "ball": ball_plan,
    "block": block_plan,
    "conveyor": conveyor_plan,
    "peg_transfer": peg_transfer_plan,
}


class ScriptedOperator:
    """Human-like operator of one task, reproducible from its seed.

    Each :meth:`reset` draws a new episode script (timing, heights, squeeze, noise) from the
    operator's generator; calling the operator on an observation returns both limbs' commanded
    targets for that control step: the leader's as the operator commands it, the follower's as
    the second limb (hand / assistant) would move.

    Args:
        task: one of ``PLANNERS``.
        seed: seed of the operator's generator.
        dt: control period (s).
        profile: an :class:`~torch_it2pf.sim.operators.profiles.OperatorProfile` or the name of
            one in ``PROFILES`` (``nominal``: the recorded datasets' operator).
    """

    def __init__(
        self,
        task: str,
        seed: int = 0,
        dt: float = CONTROL_DT,
        profile: str | OperatorProfile = "nominal",
    ) -> None:
        if task not in PLANNERS:
            raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(PLANNERS)}")
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt}")
        self.task, self.dt, self.profile = task, dt, get_profile(profile)
        self.rng = np.random.default_rng(seed)
        self._player: PlanOperator | None = None

    def reset(self, obs: Obs, layout: dict[str, np.ndarray]) -> None:
        """Plan a new episode from the first observation and the task layout."""
        plan = apply_profile(PLANNERS[self.task](obs, layout, self.rng, self.profile), self.profile)
        start = (obs["leader_pose"], obs["follower_pose"])
        self._player = PlanOperator(plan, start, self.rng, self.dt)

    def _require(self) -> PlanOperator:
        if self._player is None:
            raise RuntimeError("call reset(obs, layout) before using the operator")
        return self._player

    @property
    def done(self) -> bool:
        """The episode script is over."""
        return self._require().done

    def __call__(self, obs: Obs) -> tuple[np.ndarray, np.ndarray]:
        """``(leader_target, follower_target)`` for the current control step."""
        return self._require()(obs)


def make_operator(
    env: TeleopEnv, seed: int = 0, profile: str | OperatorProfile = "nominal"
) -> ScriptedOperator:
    """Scripted operator for ``env``'s task and control period, with operator ``profile``."""
    return ScriptedOperator(env.task_name, seed, dt=CONTROL_DT, profile=profile)
