"""Estimation of the rule consequents: RLS with dynamic forgetting factor (paper eq 12-14)."""

from .global_rls import global_regressor, split_global
from .rls import RLSDFF, RLSState
from .rls_optimizer import RLS_MODES, RLSDFFOptimizer

__all__ = ["RLSDFF", "RLSDFFOptimizer", "RLS_MODES", "RLSState", "global_regressor", "split_global"]
