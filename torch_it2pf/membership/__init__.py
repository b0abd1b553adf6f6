"""Gaussian-process interval type-2 membership functions (eq 15-20)."""

from torch_it2pf.membership.gp_membership import GPMembership
from torch_it2pf.membership.posterior import interval_bounds, rbf_kernel, rbf_posterior

__all__ = ["GPMembership", "interval_bounds", "rbf_kernel", "rbf_posterior"]
