"""GP membership bounds (eq 18-19) from factors precomputed once, for the exported step.

:meth:`torch_it2pf.membership.GPMembership.forward` evaluates, per rule ``j`` and query ``z``,

    k_j = sigma_j^2 exp(-||z - Z*||^2 / (2 eta_j^2)),   mean = mu_j(z) + k_j^T w_j,
    var = sigma_j^2 - ||L_j^-1 k_j||^2,                  [LMF, UMF] = clamp(mean -/+ alpha std),

with a triangular solve per call. Here the observation inputs are divided by the length scale in
advance (with their squared norms), and ``w_j`` and ``L_j^-T`` are stacked into one
``(m, 1 + m)`` matrix, so the correction and ``L^-1 k`` come out of a single batched matrix
product ``k^T [w, L^-T]`` instead of a kernel evaluation, a weighted sum and a triangular solve:
the same numbers up to rounding, in a third of the time at batch 1
(``benchmarks/streaming.py``, breakdown section).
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
            chol = membership.chol[:, :m, :m]
            inv_ell = (1.0 / membership.lengthscale).reshape(-1, 1, 1)
            scaled = membership.train_x[:m].unsqueeze(0) * inv_ell  # (l, m, n)
            eye = torch.eye(m, dtype=chol.dtype).expand_as(chol)
            chol_inv = torch.linalg.solve_triangular(chol, eye, upper=False)
            weights = membership.weights[:, :m].unsqueeze(-1)  # (l, m, 1)
            self.register_buffer("inv_lengthscale", inv_ell)
            self.register_buffer("inputs_t", scaled.transpose(-1, -2).contiguous())  # (l, n, m)
            self.register_buffer("sqnorm", scaled.square().sum(-1).unsqueeze(-2))  # (l, 1, m)
            self.register_buffer("factors", torch.cat([weights, chol_inv.transpose(-1, -2)],
                                                      -1).contiguous())  # (l, m, 1 + m)
            self.register_buffer("outputscale", membership.outputscale.detach().reshape(-1, 1, 1))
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
        sq = query.square().sum(-1, keepdim=True) + self.sqnorm - 2.0 * (query @ self.inputs_t)
        k_star = self.outputscale * torch.exp(-0.5 * sq.clamp_min(0.0))  # (l, N, m)
        out = k_star @ self.factors  # (l, N, 1 + m)
        mean = prior + out[:, :, 0].transpose(0, 1)
        variance = self.outputscale.squeeze(-1) - out[:, :, 1:].square().sum(-1)  # (l, N)
        half = self.alpha * variance.clamp_min(self.tiny).sqrt().transpose(0, 1)
        return (mean - half).clamp(0.0, 1.0), (mean + half).clamp(0.0, 1.0)
