"""Estimation of the rule consequents: RLS with dynamic forgetting factor (paper eq 12-14)."""

from .rls import RLSDFF, RLSState

__all__ = ["RLSDFF", "RLSState"]
