"""Gaussian interval type-2 fuzzy sets with learnable centres and widths (the classic IT2 sets).

Each rule j has, per input k, a Gaussian primary membership ``exp(-(z_k - c_jk)^2 / (2 s_jk^2))``
whose footprint of uncertainty comes from an uncertain standard deviation or an uncertain mean
(Mendel's two standard IT2 Gaussian sets, ``spread`` ``r_jk > 0``):

* ``"std"``: ``s in [sigma / (1 + r), sigma (1 + r)]``; the lower membership uses the narrow,
  the upper the wide Gaussian;
* ``"mean"``: ``c in [c - r sigma, c + r sigma]``; the upper membership is 1 between the two
  centres and the Gaussian of the nearer one outside, the lower is the Gaussian of the farther one.

The rule's firing interval is the product t-norm over the inputs, computed as the exponential of a
sum of log-grades. Widths and spreads are stored raw and mapped by softplus, so gradient descent
keeps them positive.
"""

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from torch_it2pf.constraints import inverse_softplus
from torch_it2pf.membership.base import MembershipLayer, check_centers

__all__ = ["GAUSSIAN_UNCERTAINTIES", "GaussianIT2Membership"]

GAUSSIAN_UNCERTAINTIES = ("std", "mean")


def _raw_positive(name: str, value: float | Tensor, shape: torch.Size, like: Tensor) -> Tensor:
    """``softplus^-1(value)`` broadcast to ``shape``; ValueError unless finite and > 0."""
    tensor = torch.as_tensor(value, dtype=like.dtype, device=like.device).detach()
    if not bool(torch.isfinite(tensor).all()) or not bool((tensor > 0).all()):
        raise ValueError(f"{name} must be finite and > 0")
    try:
        tensor = torch.broadcast_to(tensor, shape).clone()
    except RuntimeError as err:
        raise ValueError(
            f"{name} of shape {tuple(tensor.shape)} does not broadcast to the "
            f"centres' shape {tuple(shape)}"
        ) from err
    return inverse_softplus(tensor)


class GaussianIT2Membership(MembershipLayer):
    """Interval type-2 Gaussian rule memberships with learnable centres, widths and spreads.

    Compiles with ``torch.jit.script``. Parameters: ``centers (l, n)``, ``raw_width (l, n)``
    (``sigma = softplus(raw_width)``), ``raw_spread (l, n)`` (``r = softplus(raw_spread)``).

    Args:
        centers: initial centres ``c_j``, shape ``(l, n)``, floating (e.g. FCM centres, eq 5).
        width: initial ``sigma > 0``, a float or a tensor broadcastable to ``(l, n)``.
        spread: initial ``r > 0`` (relative to ``sigma``), broadcastable to ``(l, n)``.
        uncertainty: ``"std"`` or ``"mean"`` (see the module docstring).

    Raises:
        ValueError: on an unknown uncertainty (listing the valid ones), centres that are not a
            finite floating ``(l, n)`` tensor, or non-positive or non-broadcastable widths or
            spreads.
    """

    n_rules: int
    n_inputs: int
    uncertainty: str

    def __init__(
        self,
        centers: Tensor,
        width: float | Tensor = 1.0,
        spread: float | Tensor = 0.25,
        *,
        uncertainty: str = "std",
    ) -> None:
        super().__init__()
        if uncertainty not in GAUSSIAN_UNCERTAINTIES:
            raise ValueError(
                f"unknown uncertainty {uncertainty!r}; valid: {', '.join(GAUSSIAN_UNCERTAINTIES)}"
            )
        check_centers(centers)
        self.n_rules, self.n_inputs = int(centers.shape[0]), int(centers.shape[1])
        self.uncertainty = uncertainty
        self.centers = nn.Parameter(centers.detach().clone())
        self.raw_width = nn.Parameter(_raw_positive("width", width, centers.shape, centers))
        self.raw_spread = nn.Parameter(_raw_positive("spread", spread, centers.shape, centers))

    @property
    def width(self) -> Tensor:
        """``sigma = softplus(raw_width)``, shape ``(l, n)``."""
        return F.softplus(self.raw_width)

    @property
    def spread(self) -> Tensor:
        """``r = softplus(raw_spread)``, shape ``(l, n)``."""
        return F.softplus(self.raw_spread)

    def forward(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """Firing interval of every rule (product t-norm of the per-input IT2 grades).

        Args:
            z: inputs, shape ``(*batch, n)``.

        Returns:
            ``(lower, upper)``, each ``(*batch, l)``, with ``0 <= lower <= upper <= 1``.
        """
        if not torch.jit.is_scripting():
            self.check_input(z, self.n_inputs, self.centers.dtype)
        sigma = F.softplus(self.raw_width)
        spread = F.softplus(self.raw_spread)
        offset = z.unsqueeze(-2) - self.centers  # (*batch, l, n)
        if self.uncertainty == "std":
            sq = offset.square() * 0.5
            log_lower = -(sq * ((1.0 + spread) / sigma).square()).sum(-1)
            log_upper = -(sq / (sigma * (1.0 + spread)).square()).sum(-1)
        else:
            distance = offset.abs()
            near = torch.relu(distance - spread * sigma) / sigma
            far = distance / sigma + spread
            log_lower = -0.5 * far.square().sum(-1)
            log_upper = -0.5 * near.square().sum(-1)
        return torch.exp(log_lower), torch.exp(log_upper)

    def extra_repr(self) -> str:
        return f"n_rules={self.n_rules}, n_inputs={self.n_inputs}, uncertainty={self.uncertainty!r}"
