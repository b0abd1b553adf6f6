"""The interface every membership layer shares: ``z (*batch, n) -> (lower, upper) (*batch, l)``.

A membership layer maps (z-scored) inputs to the lower and upper firing strengths of ``l`` rules,
the interval ``[lower, upper]`` of an interval type-2 rule base (eq 19-20); a type-1 layer returns
the same tensor twice. Any module with that forward can feed
:class:`~torch_it2pf.polynomial.PolynomialOperatorLayer` and the type reducers (eq 21-23);
:func:`normalized_firing` turns the interval into the sample weights of the membership-weighted
RLS (eq 12-14).
"""

import torch
from torch import Tensor, nn

__all__ = ["MembershipLayer", "check_centers", "normalized_firing"]


def check_centers(centers: object) -> Tensor:
    """``centers`` as given, once checked to be a finite floating ``(l, n)`` tensor, l, n >= 1."""
    if not isinstance(centers, Tensor) or centers.dim() != 2 or min(centers.shape) < 1:
        raise ValueError(
            "centers must be a tensor of shape (l, n) with l, n >= 1, got "
            f"{getattr(centers, 'shape', type(centers).__name__)}"
        )
    if not centers.is_floating_point() or not bool(torch.isfinite(centers).all()):
        raise ValueError("centers must be finite and floating")
    return centers


class MembershipLayer(nn.Module):
    """Base class of the membership layers: ``forward(z) -> (lower, upper)``.

    Subclasses set ``n_rules`` (``l``) and ``n_inputs`` (``n``) and implement :meth:`forward`.
    """

    def forward(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """Lower and upper firing strengths of every rule.

        Args:
            z: inputs, shape ``(*batch, n)``.

        Returns:
            ``(lower, upper)``, each ``(*batch, l)``, with ``0 <= lower <= upper <= 1``.
        """
        raise NotImplementedError(f"{type(self).__name__} must implement forward(z)")

    @torch.jit.unused
    def check_input(self, z: Tensor, n_inputs: int, dtype: torch.dtype) -> None:
        """Raise ValueError unless ``z`` is a finite ``(*batch, n_inputs)`` tensor of ``dtype``."""
        if not isinstance(z, Tensor):
            raise ValueError(f"z must be a torch.Tensor, got {type(z).__name__}")
        if z.dim() < 1 or z.shape[-1] != n_inputs:
            raise ValueError(f"z must have shape (*batch, {n_inputs}), got {tuple(z.shape)}")
        if z.dtype != dtype:
            raise ValueError(f"z has dtype {z.dtype} but the layer's parameters have {dtype}")
        if not bool(torch.isfinite(z).all()):
            raise ValueError("z contains NaN or inf")


def normalized_firing(lower: Tensor, upper: Tensor) -> Tensor:
    """RLS sample weights from a firing interval: the midpoint, normalised over the rules.

    ``lambda_j = m_j / sum_k m_k`` with ``m = (lower + upper) / 2``: in ``[0, 1]``, summing to 1
    wherever any rule fires, all 0 where none does (so no rule's RLS is updated or forgets, eq
    12-14). For a type-1 layer whose grades already sum to 1 (FCM, eq 6) it returns them
    unchanged up to rounding. TorchScript-compatible.

    Args:
        lower: lower firing strengths, shape ``(*batch, l)``.
        upper: upper firing strengths, shape ``(*batch, l)``.

    Returns:
        Normalised weights, shape ``(*batch, l)``.
    """
    mid = 0.5 * (lower + upper)
    total = mid.sum(-1, keepdim=True)
    return mid / torch.where(total > 0, total, torch.ones_like(total))
