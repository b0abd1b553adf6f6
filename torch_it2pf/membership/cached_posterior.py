"""GP membership bounds (eq 18-19) from factors precomputed once: the inference form.

:meth:`torch_it2pf.membership.GPMembership.forward` evaluates, per rule ``j`` and query ``z``,

    k_j = sigma_j^2 exp(-||z - Z*||^2 / (2 eta_j^2)),   mean = mu_j(z) + k_j^T w_j,
    var = sigma_j^2 - ||L_j^-1 k_j||^2,                  [LMF, UMF] = clamp(mean -/+ alpha std),

rescaling the observation inputs by the length scale on every call. The rules share the
observation inputs ``Z*`` and each has one length scale, so here the exponent
``log sigma_j^2 - ||z - Z*_i||^2 / (2 eta_j^2)`` is expanded into
``b_ji + eta_j^-2 q_i`` with ``q_i = z . Z*_i - |z|^2 / 2 = [z, z^2] A_i`` one small product
for all rules (``A (2 n, m)``, ``b (l, 1, m)`` precomputed) and one ``addcmul`` that lays the
kernel out as ``(l, N, m)``; the correction ``k^T w`` and (after :func:`low_rank_variance`) the
rank-``r`` variance projection are one batched product with the ``(l, m, 1 + r)`` matrix
``projection = [w, B]``, else ``L^-1 k`` is a triangular solve with the cached Cholesky factor.
(Storing ``L^-1`` instead, to fold the correction and the solve into one product, was slower at
every batch size: the dense inverse reads twice the memory of the triangular solve.) The same
numbers as the membership module up to rounding (the expanded square costs about
``1e-16 (|log sigma^2| + (|z|^2 + |Z*|^2) / eta^2)`` in the exponent).

The solve reads ``l m^2 / 2`` numbers per call (2 MiB for 8 rules, m = 256: more than a core's
L2 cache), about 90 us of a 1 kHz streaming step. :func:`low_rank_variance` is the
opt-in alternative for a deployed copy: ``L^-1 k`` lives, numerically, in a subspace of a few
dozen dimensions when the kernel is smooth, so a rank-``r`` projection (``l m r`` numbers)
replaces the solve with a variance error bounded at the probe points
(``benchmarks/streaming.py`` reports rank, error and latency).

:func:`posterior_factors` computes the buffers from a fitted membership; under autograd it is
differentiable in every hyperparameter, so gradient tuning substitutes them into the same module
(``torch.func.functional_call``) instead of evaluating a second copy of the posterior.
"""

from typing import Final

import torch
from torch import Tensor, nn

__all__ = [
    "CachedGPPosterior",
    "FACTOR_NAMES",
    "exact_variance",
    "low_rank_variance",
    "posterior_factors",
]

#: Buffers of :class:`CachedGPPosterior`, in the order :func:`posterior_factors` returns them.
FACTOR_NAMES = (
    "inv_lengthscale",
    "inputs",
    "kernel_map",
    "kernel_scale",
    "kernel_bias",
    "projection",
    "chol",
    "outputscale",
    "band",
)


def posterior_factors(
    membership, used: bool = True, refactorize: bool = False
) -> dict[str, Tensor]:
    """The cached-posterior buffers of a fitted :class:`~torch_it2pf.membership.GPMembership`.

    Args:
        membership: the fitted membership module.
        used: False for the type-1 ablations (no GP was fitted): zero-size factors.
        refactorize: recompute the Cholesky factor and weights from the current
            hyperparameters (differentiably) instead of reading the cached ones.

    Returns:
        ``{name: tensor}`` for :data:`FACTOR_NAMES`: ``inv_lengthscale (l, 1, 1)``, scaled
        observation inputs ``(l, m, n)``, the kernel exponent's map ``A (2 n, m)``, scale
        ``eta^-2 (l, 1, 1)`` and bias ``b (l, 1, m)`` (module docstring), the posterior
        weights as ``projection (l, m, 1)``, Cholesky factors ``(l, m, m)``, kernel variances
        ``(l,)``, ``band = alpha [-1, 1]`` ``(2, 1, 1)``.
    """
    m = membership.chol.shape[-1] if used else 0
    if refactorize and used:
        chol, weights = membership.factorize()
    else:
        chol, weights = membership.chol[:, :m, :m], membership.weights[:, :m]
    inv_ell = (1.0 / membership.lengthscale).reshape(-1, 1, 1)
    observed = membership.train_x[:m]  # (m, n), shared by the rules
    scaled = observed.unsqueeze(0) * inv_ell  # (l, m, n)
    # exponent = log s^2 - |Z*/eta|^2 / 2 + (z . Z* - |z|^2 / 2) / eta^2
    kernel_map = torch.cat([observed, torch.full_like(observed, -0.5)], -1).T.contiguous()
    log_outputscale = membership.outputscale.log().reshape(-1, 1)
    return {
        "inv_lengthscale": inv_ell,
        "inputs": scaled,
        "kernel_map": kernel_map,
        "kernel_scale": inv_ell.square(),
        "kernel_bias": (log_outputscale - 0.5 * scaled.square().sum(-1)).unsqueeze(1),
        "projection": weights.unsqueeze(-1),
        "chol": chol,
        "outputscale": membership.outputscale.reshape(-1),
        "band": membership.alpha
        * torch.tensor([-1.0, 1.0], dtype=inv_ell.dtype, device=inv_ell.device).reshape(2, 1, 1),
    }


class CachedGPPosterior(nn.Module):
    """Interval membership grades of ``l`` rules at query points, from a fitted GP (eq 18-19).

    Args:
        membership: a fitted :class:`~torch_it2pf.membership.GPMembership`.
        used: False for the type-1 ablations (no GP was fitted): the module then holds
            zero-size factors and is never called.
    """

    tiny: Final[float]  # a constant of the scripted module

    def __init__(self, membership, used: bool = True) -> None:
        super().__init__()
        with torch.no_grad():
            for name, value in posterior_factors(membership, used).items():
                self.register_buffer(name, value.detach().clone())
        self.tiny = float(torch.finfo(self.chol.dtype).tiny)
        # (l, m, r) projection replacing the solve after low_rank_variance(); r = 0: exact
        self.register_buffer("basis", self.chol.new_zeros(self.chol.shape[0], 0, 0))

    def forward(self, z: Tensor, prior: Tensor) -> tuple[Tensor, Tensor]:
        """LMF and UMF at ``z``.

        Args:
            z: ``(N, n)`` filtered z-scores.
            prior: ``(N, l)`` FCM grades at ``z`` (the GP prior mean, eq 15).

        Returns:
            ``(lower, upper)``, each ``(N, l)``, with ``0 <= lower <= upper <= 1``.
        """
        lower, upper = self.interval(z, prior)[0].unbind(0)
        return lower, upper

    @torch.jit.export
    def interval(self, z: Tensor, prior: Tensor) -> tuple[Tensor, Tensor]:
        """:meth:`forward` as one ``(2, N, l)`` tensor ``[lower; upper]`` and the posterior
        variance ``var_j(z)`` as ``(N, l)`` (floored at the dtype's tiny)."""
        offset = torch.cat([z, z * z], -1).mm(self.kernel_map)  # (N, m): z . Z* - |z|^2 / 2
        k_star = torch.addcmul(self.kernel_bias, self.kernel_scale, offset).exp()  # (l, N, m)
        # (N, l, 1 + r): [k^T w, k^T B]
        projected = torch.bmm(k_star, self.projection).transpose(0, 1)
        mean = prior + projected.select(-1, 0)
        rank = self.basis.size(-1)
        if rank > 0:
            variance = self.outputscale - projected.narrow(-1, 1, rank).square().sum(-1)
        else:
            v = torch.linalg.solve_triangular(self.chol, k_star.transpose(1, 2), upper=False)
            variance = self.outputscale - v.square().sum(-2).transpose(0, 1)
        variance = variance.clamp_min(self.tiny)  # (N, l)
        # mean -/+ alpha std
        return torch.addcmul(mean, variance.sqrt(), self.band).clamp(0.0, 1.0), variance


def exact_variance(posterior: CachedGPPosterior) -> None:
    """Undoes :func:`low_rank_variance`: ``posterior`` evaluates the exact solve again."""
    chol = posterior.chol
    posterior.basis = chol.new_zeros(chol.shape[0], 0, 0)
    posterior.projection = posterior.projection[..., :1].contiguous()


def low_rank_variance(
    posterior: CachedGPPosterior, probes: Tensor, tolerance: float = 1e-12
) -> int:
    """Opt-in, for deployment: ``posterior``'s triangular solve replaced by a rank-r projection.

    ``v = L^-1 k`` of the probe queries spans, numerically, a subspace of few dimensions
    (smooth kernels); with its top ``r`` left singular vectors ``U_r``,
    ``||L^-1 k||^2 ~ ||k^T B||^2`` with ``B = L^-T U_r (l, m, r)``: a product with ``r``
    columns instead of a solve with ``m``. ``r`` is the smallest rank whose discarded
    singular values are all ``<= sqrt(tolerance)``, so at every probe the variance is off by at
    most ``tolerance``. Tuning's substitution does not know this buffer: use it on a copy
    for export.

    Args:
        posterior: the module to change in place.
        probes: ``(M, n)`` query points in z-score units (e.g. the training inputs).
        tolerance: the largest variance error accepted at the probes.

    Returns:
        The rank ``r`` kept (``m`` means no saving: the exact solve is kept).
    """
    if probes.dim() != 2 or probes.shape[1] != posterior.inputs.shape[-1]:
        raise ValueError(
            f"probes must be (M, {posterior.inputs.shape[-1]}), got {tuple(probes.shape)}"
        )
    if not tolerance > 0:
        raise ValueError(f"tolerance must be > 0, got {tolerance}")
    with torch.no_grad():
        query = probes.to(posterior.chol).unsqueeze(0) * posterior.inv_lengthscale
        sq = torch.cdist(posterior.inputs, query).square()
        k_star = posterior.outputscale.reshape(-1, 1, 1) * torch.exp(-0.5 * sq)  # (l, m, M)
        v = torch.linalg.solve_triangular(posterior.chol, k_star, upper=False)
        u, sigma, _ = torch.linalg.svd(v, full_matrices=False)
        keep = int((sigma > tolerance**0.5).sum(-1).max())
        m = posterior.chol.shape[-1]
        exact_variance(posterior)
        if keep >= m // 2:  # no faster than the solve
            return m
        basis = torch.linalg.solve_triangular(
            posterior.chol.transpose(-1, -2), u[..., :keep], upper=True
        ).contiguous()
    posterior.basis = basis
    posterior.projection = torch.cat([posterior.projection, basis], -1)
    return keep
