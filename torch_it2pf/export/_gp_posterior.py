"""GP membership bounds (eq 18-19) from factors precomputed once, for the exported step.

:meth:`torch_it2pf.membership.GPMembership.forward` evaluates, per rule ``j`` and query ``z``,

    k_j = sigma_j^2 exp(-||z - Z*||^2 / (2 eta_j^2)),   mean = mu_j(z) + k_j^T w_j,
    var = sigma_j^2 - ||L_j^-1 k_j||^2,                  [LMF, UMF] = clamp(mean -/+ alpha std),

rescaling the observation inputs by the length scale on every call. Here they are rescaled once
and their squared norms stored, so the kernel is one batched product and a few elementwise
operations; the correction is a batched matrix-vector product and ``L^-1 k`` a triangular solve
with the cached Cholesky factor, as in the eager model. (Storing ``L^-1`` instead, to fold the
correction and the solve into one product, was slower at every batch size: the dense inverse
reads twice the memory of the triangular solve.) The same numbers up to rounding.
"""

import torch
from torch import Tensor, nn

__all__ = ["CachedGPPosterior"]


class CachedGPPosterior(nn.Module):
    """Interval membership grades of ``l`` rules at query points, from a fitted GP (eq 18-19).

    Args:
        membership: a fitted :class:`~torch_it2pf.membership.GPMembership`.
        used: False for the type-1 ablations (no GP was fitted): the module then holds
            zero-size factors and is never called.
    """

    alpha: float
    tiny: float

    def __init__(self, membership, used: bool = True) -> None:
        super().__init__()
        with torch.no_grad():
            m = membership.chol.shape[-1] if used else 0
            chol = membership.chol[:, :m, :m].clone()
            inv_ell = (1.0 / membership.lengthscale).reshape(-1, 1, 1)
            scaled = membership.train_x[:m].unsqueeze(0) * inv_ell  # (l, m, n)
            self.register_buffer("inv_lengthscale", inv_ell)
            self.register_buffer("inputs", scaled)
            self.register_buffer("sqnorm", scaled.square().sum(-1, keepdim=True))  # (l, m, 1)
            self.register_buffer("weights", membership.weights[:, :m].unsqueeze(-2).clone())
            self.register_buffer("chol", chol)
            self.register_buffer("outputscale", membership.outputscale.detach().reshape(-1, 1))
            self.alpha = float(membership.alpha.detach())
        self.tiny = float(torch.finfo(chol.dtype).tiny)

    def forward(self, z: Tensor, prior: Tensor) -> tuple[Tensor, Tensor]:
        """LMF and UMF at ``z``.

        Args:
            z: ``(N, n)`` filtered z-scores.
            prior: ``(N, l)`` FCM grades at ``z`` (the GP prior mean, eq 15).

        Returns:
            ``(lower, upper)``, each ``(N, l)``, with ``0 <= lower <= upper <= 1``.
        """
        query = z.unsqueeze(0) * self.inv_lengthscale  # (l, N, n)
        sq = self.sqnorm + query.square().sum(-1).unsqueeze(-2) - 2.0 * (
            self.inputs @ query.transpose(-1, -2))  # (l, m, N)
        k_star = self.outputscale.unsqueeze(-1) * torch.exp(-0.5 * sq.clamp_min(0.0))
        mean = prior + (self.weights @ k_star).squeeze(-2).transpose(0, 1)
        v = torch.linalg.solve_triangular(self.chol, k_star, upper=False)
        variance = self.outputscale - v.square().sum(-2)  # (l, N)
        half = self.alpha * variance.clamp_min(self.tiny).sqrt().transpose(0, 1)
        return (mean - half).clamp(0.0, 1.0), (mean + half).clamp(0.0, 1.0)
