"""GP membership bounds (eq 18-19) from factors precomputed once: the inference form.

:meth:`torch_it2pf.membership.GPMembership.forward` evaluates, per rule ``j`` and query ``z``,

    k_j = sigma_j^2 exp(-||z - Z*||^2 / (2 eta_j^2)),   mean = mu_j(z) + k_j^T w_j,
    var = sigma_j^2 - ||L_j^-1 k_j||^2,                  [LMF, UMF] = clamp(mean -/+ alpha std),

rescaling the observation inputs by the length scale on every call. Here they are rescaled once
and their squared norms stored, so the kernel is one batched product and a few elementwise
operations; the correction is a batched matrix-vector product and ``L^-1 k`` a triangular solve
with the cached Cholesky factor. (Storing ``L^-1`` instead, to fold the correction and the solve
into one product, was slower at every batch size: the dense inverse reads twice the memory of
the triangular solve.) The same numbers as the membership module up to rounding.

:func:`posterior_factors` computes the buffers from a fitted membership; under autograd it is
differentiable in every hyperparameter, so gradient tuning substitutes them into the same module
(``torch.func.functional_call``) instead of evaluating a second copy of the posterior.
"""

import torch
from torch import Tensor, nn

__all__ = ["CachedGPPosterior", "FACTOR_NAMES", "posterior_factors"]

#: Buffers of :class:`CachedGPPosterior`, in the order :func:`posterior_factors` returns them.
FACTOR_NAMES = ("inv_lengthscale", "inputs", "sqnorm", "weights", "chol", "outputscale", "alpha")


def posterior_factors(membership, used: bool = True, refactorize: bool = False
                      ) -> dict[str, Tensor]:
    """The cached-posterior buffers of a fitted :class:`~torch_it2pf.membership.GPMembership`.

    Args:
        membership: the fitted membership module.
        used: False for the type-1 ablations (no GP was fitted): zero-size factors.
        refactorize: recompute the Cholesky factor and weights from the current
            hyperparameters (differentiably) instead of reading the cached ones.

    Returns:
        ``{name: tensor}`` for :data:`FACTOR_NAMES`: ``inv_lengthscale (l, 1, 1)``, scaled
        observation inputs ``(l, m, n)``, their squared norms ``(l, m, 1)``, posterior weights
        ``(l, 1, m)``, Cholesky factors ``(l, m, m)``, kernel variances ``(l, 1)``, alpha ``()``.
    """
    m = membership.chol.shape[-1] if used else 0
    if refactorize and used:
        chol, weights = membership.factorize()
    else:
        chol, weights = membership.chol[:, :m, :m], membership.weights[:, :m]
    inv_ell = (1.0 / membership.lengthscale).reshape(-1, 1, 1)
    scaled = membership.train_x[:m].unsqueeze(0) * inv_ell  # (l, m, n)
    return {"inv_lengthscale": inv_ell, "inputs": scaled,
            "sqnorm": scaled.square().sum(-1, keepdim=True), "weights": weights.unsqueeze(-2),
            "chol": chol, "outputscale": membership.outputscale.reshape(-1, 1),
            "alpha": membership.alpha.reshape(())}


class CachedGPPosterior(nn.Module):
    """Interval membership grades of ``l`` rules at query points, from a fitted GP (eq 18-19).

    Args:
        membership: a fitted :class:`~torch_it2pf.membership.GPMembership`.
        used: False for the type-1 ablations (no GP was fitted): the module then holds
            zero-size factors and is never called.
    """

    tiny: float

    def __init__(self, membership, used: bool = True) -> None:
        super().__init__()
        with torch.no_grad():
            for name, value in posterior_factors(membership, used).items():
                self.register_buffer(name, value.detach().clone())
        self.tiny = float(torch.finfo(self.chol.dtype).tiny)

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
