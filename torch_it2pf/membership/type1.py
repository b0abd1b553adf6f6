"""Type-1 membership layer: the FCM grade of eq 6 as both bounds (no footprint of uncertainty)."""

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from torch_it2pf.clustering import fcm_grades
from torch_it2pf.constraints import inverse_softplus
from torch_it2pf.membership.base import MembershipLayer, check_centers

__all__ = ["FCMMembership"]


class FCMMembership(MembershipLayer):
    """Fuzzy c-means grades ``w_j(z)`` (eq 6) as a type-1 layer: ``lower = upper = w``.

    This is the membership of the type-1 ablation of Table I. The grades sum to 1 over the rules,
    so they are also the RLS weights of GP-IT2PFL (eq 12-14). The exponent is stored raw,
    ``chi = 1 + softplus(raw_chi)``, as in :class:`~torch_it2pf.membership.GPMembership`, so a
    learnable chi stays above 1. Compiles with ``torch.jit.script``.

    Args:
        centers: cluster centres ``c_j``, shape ``(l, n)`` (e.g. from
            :func:`~torch_it2pf.clustering.fuzzy_c_means`), floating.
        chi: fuzzy partition exponent ``chi > 1``.
        learn_centers: make the centres an ``nn.Parameter`` (else a buffer).
        learn_chi: make ``raw_chi`` an ``nn.Parameter`` (else a buffer).

    Raises:
        ValueError: on centres that are not a finite floating ``(l, n)`` tensor or ``chi <= 1``.
    """

    n_rules: int
    n_inputs: int

    def __init__(
        self,
        centers: Tensor,
        chi: float = 2.0,
        *,
        learn_centers: bool = False,
        learn_chi: bool = False,
    ) -> None:
        super().__init__()
        check_centers(centers)
        if not 1.0 < float(chi) < math.inf:
            raise ValueError(f"chi must be finite and > 1, got {chi}")
        self.n_rules, self.n_inputs = int(centers.shape[0]), int(centers.shape[1])
        excess = centers.new_tensor(float(chi) - 1.0)
        raw_chi = inverse_softplus(excess)
        if learn_centers:
            self.centers = nn.Parameter(centers.detach().clone())
        else:
            self.register_buffer("centers", centers.detach().clone())
        if learn_chi:
            self.raw_chi = nn.Parameter(raw_chi)
        else:
            self.register_buffer("raw_chi", raw_chi)

    @property
    def chi(self) -> Tensor:
        """``chi = 1 + softplus(raw_chi)``, 0-d."""
        return 1.0 + F.softplus(self.raw_chi)

    def forward(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """FCM grades as the firing interval.

        Args:
            z: z-scored inputs, shape ``(*batch, n)``.

        Returns:
            ``(grade, grade)``, each ``(*batch, l)``: in ``[0, 1]``, each row summing to 1.
        """
        if not torch.jit.is_scripting():
            self.check_input(z, self.n_inputs, self.centers.dtype)
        grade = fcm_grades(z, self.centers, 1.0 + F.softplus(self.raw_chi))
        return grade, grade

    def extra_repr(self) -> str:
        return f"n_rules={self.n_rules}, n_inputs={self.n_inputs}"
