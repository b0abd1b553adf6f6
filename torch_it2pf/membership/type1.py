"""Type-1 membership layer: the FCM grade of eq 6 as both bounds (no footprint of uncertainty)."""

import torch
from torch import Tensor, nn

from torch_it2pf.clustering import fcm_membership
from torch_it2pf.membership.base import MembershipLayer

__all__ = ["FCMMembership"]


class FCMMembership(MembershipLayer):
    """Fuzzy c-means grades ``w_j(z)`` (eq 6) as a type-1 layer: ``lower = upper = w``.

    This is the membership of the type-1 ablation of Table I. The grades sum to 1 over the rules,
    so they are also the RLS weights of GP-IT2PFL (eq 12-14). Compiles with ``torch.jit.script``.

    Args:
        centers: cluster centres ``c_j``, shape ``(l, n)`` (e.g. from
            :func:`~torch_it2pf.clustering.fuzzy_c_means`), floating.
        chi: fuzzy partition exponent ``chi > 1`` (fixed).
        learn_centers: make the centres an ``nn.Parameter`` (trainable by gradient); otherwise
            they are a buffer.

    Raises:
        ValueError: on centres that are not a finite floating ``(l, n)`` tensor or ``chi <= 1``.
    """

    n_rules: int
    n_inputs: int
    chi: float

    def __init__(self, centers: Tensor, chi: float = 2.0, *, learn_centers: bool = False) -> None:
        super().__init__()
        if not isinstance(centers, Tensor) or centers.dim() != 2 or min(centers.shape) < 1:
            raise ValueError("centers must be a tensor of shape (l, n) with l, n >= 1, got "
                             f"{getattr(centers, 'shape', type(centers).__name__)}")
        if not centers.is_floating_point() or not bool(torch.isfinite(centers).all()):
            raise ValueError("centers must be finite and floating")
        if not float(chi) > 1.0:
            raise ValueError(f"chi must be > 1, got {chi}")
        self.n_rules, self.n_inputs = int(centers.shape[0]), int(centers.shape[1])
        self.chi = float(chi)
        if learn_centers:
            self.centers = nn.Parameter(centers.detach().clone())
        else:
            self.register_buffer("centers", centers.detach().clone())

    def forward(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """FCM grades as the firing interval.

        Args:
            z: z-scored inputs, shape ``(*batch, n)``.

        Returns:
            ``(grade, grade)``, each ``(*batch, l)``: in ``[0, 1]``, each row summing to 1.
        """
        if not torch.jit.is_scripting():
            self.check_input(z, self.n_inputs, self.centers.dtype)
        grade = fcm_membership(z, self.centers, self.chi)
        return grade, grade

    def extra_repr(self) -> str:
        return f"n_rules={self.n_rules}, n_inputs={self.n_inputs}, chi={self.chi}"
