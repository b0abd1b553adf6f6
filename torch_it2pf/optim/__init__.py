"""Estimation of the rule consequents: RLS with dynamic forgetting factor (paper eq 12-14)."""

from .global_rls import global_regressor, split_global
from .rls import RLSDFF, RLSState

__all__ = ["RLSDFF", "RLSState", "global_regressor", "split_global"]
