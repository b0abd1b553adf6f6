"""Membership layers, all ``z (*batch, n) -> (lower, upper) (*batch, l)``: GP interval type-2
(eq 15-20), type-1 FCM grade (eq 6) and Gaussian interval type-2 sets."""

from torch_it2pf.membership.base import MembershipLayer, normalized_firing
from torch_it2pf.membership.gaussian_it2 import GAUSSIAN_UNCERTAINTIES, GaussianIT2Membership
from torch_it2pf.membership.gp_membership import GPMembership
from torch_it2pf.membership.posterior import interval_bounds, rbf_posterior
from torch_it2pf.membership.type1 import FCMMembership

__all__ = [
    "GAUSSIAN_UNCERTAINTIES",
    "FCMMembership",
    "GPMembership",
    "GaussianIT2Membership",
    "MembershipLayer",
    "interval_bounds",
    "normalized_firing",
    "rbf_posterior",
]
