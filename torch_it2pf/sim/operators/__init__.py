"""Scripted human-like operators: task plans, minimum-jerk motion, tremor and sensor noise."""

from torch_it2pf.sim.operators.base import Phase, Plan, PlanOperator
from torch_it2pf.sim.operators.motion import LimbNoise, Tremor, min_jerk, phase_timer
from torch_it2pf.sim.operators.profiles import (
    PROFILES,
    OperatorProfile,
    apply_profile,
    get_profile,
)
from torch_it2pf.sim.operators.scripted import PLANNERS, ScriptedOperator, make_operator

__all__ = [
    "PLANNERS",
    "PROFILES",
    "LimbNoise",
    "OperatorProfile",
    "Phase",
    "Plan",
    "PlanOperator",
    "ScriptedOperator",
    "Tremor",
    "apply_profile",
    "get_profile",
    "make_operator",
    "min_jerk",
    "phase_timer",
]
