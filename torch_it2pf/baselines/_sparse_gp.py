"""Sparse GP regression (SGPR, Titsias 2009) for the GP baseline beyond a few thousand samples.

``p`` independent GPs (one per output) with constant mean ``c_k``, ARD squared-exponential kernel
and Gaussian noise, as :mod:`._exact_gp`, but conditioned through ``M`` inducing inputs ``Z``
(a seeded random subset of the training inputs, shared by the outputs). The hyperparameters
maximise the collapsed variational bound

    F = log N(y | c, Q + sigma^2 I) - tr(K - Q) / (2 sigma^2),   Q = K_fZ K_ZZ^-1 K_Zf,

by L-BFGS, at O(N M^2) per evaluation instead of the exact GP's O(N^3). The posterior mean is

    m(u*) = c + k(u*, Z) alpha,   alpha = (K_ZZ + K_Zf K_fZ / sigma^2)^-1 K_Zf (y - c) / sigma^2,

the form of :func:`._exact_gp.rbf_posterior_mean` with ``Z`` in place of the training inputs, so
the regressor's buffers and prediction are shared with the exact GP.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from torch_it2pf.constraints import inverse_softplus
from torch_it2pf.linalg import cholesky_with_jitter, rbf_kernel

__all__ = ["train_sparse_gp"]

_HINT = "check the sparse GP hyperparameters and inducing points"


def _factors(
    u: Tensor, y: Tensor, z: Tensor, raw: dict[str, Tensor], min_noise: float, jitter: float
) -> tuple[Tensor, dict[str, Tensor]]:
    """The negative bound per datum summed over outputs, and the posterior-mean weights."""
    n, m = u.shape[0], z.shape[0]
    lengthscale, outputscale = F.softplus(raw["lengthscale"]), F.softplus(raw["outputscale"])
    noise = F.softplus(raw["noise"]) + min_noise  # (p,)
    residual = y.T - raw["constant"].unsqueeze(-1)  # (p, N)
    eye = torch.eye(m, dtype=u.dtype, device=u.device)
    k_zz = rbf_kernel(z, z, lengthscale, outputscale) + jitter * outputscale.reshape(-1, 1, 1) * eye
    chol_z = cholesky_with_jitter(k_zz, _HINT)
    sigma = noise.sqrt().reshape(-1, 1, 1)
    a = (
        torch.linalg.solve_triangular(
            chol_z, rbf_kernel(z, u, lengthscale, outputscale), upper=False
        )
        / sigma
    )  # (p, M, N)
    chol_b = cholesky_with_jitter(eye + a @ a.transpose(-1, -2), _HINT)
    c = torch.linalg.solve_triangular(chol_b, a @ residual.unsqueeze(-1), upper=False) / sigma
    bound = (
        -0.5 * n * math.log(2.0 * math.pi)
        - torch.diagonal(chol_b, dim1=-2, dim2=-1).log().sum(-1)
        - 0.5 * n * noise.log()
        - 0.5 * residual.square().sum(-1) / noise
        + 0.5 * c.square().sum((-1, -2))
        - 0.5 * n * outputscale / noise
        + 0.5 * a.square().sum((-1, -2))
    )
    back = torch.linalg.solve_triangular(chol_b.transpose(-1, -2), c, upper=True)
    alpha = torch.linalg.solve_triangular(chol_z.transpose(-1, -2), back, upper=True)
    weights = {
        "lengthscale": lengthscale,
        "outputscale": outputscale,
        "noise": noise,
        "constant": raw["constant"],
        "alpha": alpha.squeeze(-1),
    }
    return -(bound / n).sum(), weights


def train_sparse_gp(
    u: Tensor,
    y: Tensor,
    n_inducing: int,
    iterations: int,
    min_noise: float,
    seed: int,
    fit_points: int,
    jitter: float = 1e-6,
) -> dict[str, Tensor]:
    """Fits ``p`` sparse GPs and returns the buffers of the posterior mean.

    The hyperparameters maximise the bound of a seeded subset of ``fit_points`` samples (each
    evaluation then costs O(fit_points M^2)); the posterior mean conditions on all N samples.

    Args:
        u: ``(N, d)`` training inputs (z-scored).
        y: ``(N, p)`` standardised training targets.
        n_inducing: ``M``, the number of inducing inputs (a seeded subset of ``u``).
        iterations: L-BFGS iterations at most.
        min_noise: lower bound of the noise variance.
        seed: seed of the inducing-input and subset choices.
        fit_points: samples whose bound the hyperparameters maximise.
        jitter: added to ``K_ZZ``'s diagonal, relative to the kernel variance.

    Returns:
        ``train_inputs (M, d)`` (the inducing inputs), ``lengthscale (p, d)``,
        ``outputscale (p,)``, ``constant (p,)``, ``noise (p,)``, ``alpha (p, M)``.
    """
    n, p = y.shape
    generator = torch.Generator().manual_seed(seed)
    rows = torch.randperm(n, generator=generator)[: min(n_inducing, n)].sort().values
    z = u[rows]
    subset = torch.randperm(n, generator=generator)[: min(fit_points, n)].sort().values
    u_fit, y_fit = u[subset], y[subset]
    like = u.new_ones(p)
    raw = {
        "lengthscale": inverse_softplus(u.new_ones(p, u.shape[1])),
        "outputscale": inverse_softplus(like),
        "noise": inverse_softplus(0.1 * like),
        "constant": u.new_zeros(p),
    }
    for value in raw.values():
        value.requires_grad_(True)
    optimizer = torch.optim.LBFGS(
        list(raw.values()),
        lr=1.0,
        max_iter=iterations,
        history_size=20,
        line_search_fn="strong_wolfe",
        tolerance_grad=1e-7,
        tolerance_change=1e-10,
    )

    def closure() -> Tensor:
        optimizer.zero_grad()
        loss, _ = _factors(u_fit, y_fit, z, raw, min_noise, jitter)
        loss.backward()
        return loss

    optimizer.step(closure)
    with torch.no_grad():
        _, weights = _factors(u, y, z, raw, min_noise, jitter)
    return {"train_inputs": z.clone(), **{k: v.detach().clone() for k, v in weights.items()}}
