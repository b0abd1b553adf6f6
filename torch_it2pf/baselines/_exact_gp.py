"""Independent exact GPs (one per output), trained with GPyTorch, evaluated in plain torch.

Each output dimension ``k`` has its own GP with constant mean ``c_k``, ARD squared-exponential
kernel ``s_k exp(-|| (u - u') / l_k ||^2 / 2)`` and Gaussian noise ``sigma_k^2``; GPyTorch holds the
``p`` GPs as one batch (``batch_shape = (p,)``) and fits the hyperparameters by Adam on the exact
marginal log-likelihood. After training, the posterior mean is

    m_k(u*) = c_k + k_k(u*, U) alpha_k,    alpha_k = (K_k(U, U) + sigma_k^2 I)^{-1} (y_k - c_k),

so prediction needs only ``U`` and the weights ``alpha`` (computed once by Cholesky), no GPyTorch:
:func:`rbf_posterior_mean` is TorchScript-compatible.
"""

from __future__ import annotations

import gpytorch
import torch
from torch import Tensor
from tqdm.auto import tqdm

from torch_it2pf.linalg import cholesky_with_jitter, rbf_kernel

__all__ = [
    "BatchIndependentExactGP",
    "posterior_mean_weights",
    "rbf_posterior_mean",
    "train_exact_gp",
]


class BatchIndependentExactGP(gpytorch.models.ExactGP):
    """``p`` independent exact GPs on shared inputs ``(p, m, d)`` with targets ``(p, m)``."""

    def __init__(
        self, train_x: Tensor, train_y: Tensor, likelihood: gpytorch.likelihoods.GaussianLikelihood
    ) -> None:
        super().__init__(train_x, train_y, likelihood)
        batch = torch.Size([train_y.shape[0]])
        self.mean_module = gpytorch.means.ConstantMean(batch_shape=batch)
        self.covar_module = gpytorch.kernels.ScaleKernel(
            gpytorch.kernels.RBFKernel(ard_num_dims=train_x.shape[-1], batch_shape=batch),
            batch_shape=batch,
        )

    def forward(self, x: Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def train_exact_gp(
    u: Tensor,
    y: Tensor,
    iterations: int,
    learning_rate: float,
    min_noise: float,
    progress: bool = False,
) -> tuple[BatchIndependentExactGP, gpytorch.likelihoods.GaussianLikelihood]:
    """Fits the hyperparameters of ``p`` independent GPs by Adam on the exact MLL.

    Args:
        u: ``(m, d)`` training inputs.
        y: ``(m, p)`` training targets (standardise them first).
        iterations: Adam steps.
        learning_rate: Adam step size.
        min_noise: lower bound of the noise variance ``sigma_k^2``.
        progress: show a tqdm bar.

    Returns:
        The model and likelihood, in eval mode.
    """
    p = y.shape[1]
    likelihood = gpytorch.likelihoods.GaussianLikelihood(
        batch_shape=torch.Size([p]), noise_constraint=gpytorch.constraints.GreaterThan(min_noise)
    )
    model = BatchIndependentExactGP(u.expand(p, *u.shape), y.T.contiguous(), likelihood)
    model.to(u.dtype)
    likelihood.to(u.dtype)
    model.train()
    likelihood.train()
    optimizer = torch.optim.Adam(model.parameters(), lr=learning_rate)  # includes likelihood
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    for _ in tqdm(range(iterations), desc="GP fit", disable=not progress):
        optimizer.zero_grad()
        loss = -mll(model(*model.train_inputs), model.train_targets).sum()
        loss.backward()
        optimizer.step()
    model.eval()
    likelihood.eval()
    return model, likelihood


def rbf_posterior_mean(
    u: Tensor,
    train_u: Tensor,
    lengthscale: Tensor,
    outputscale: Tensor,
    constant: Tensor,
    alpha: Tensor,
) -> Tensor:
    """Posterior means ``(B, p)`` at ``u (B, d)``: ``c + k(u, U) alpha`` with ``alpha (p, m)``.

    TorchScript-compatible.
    """
    k = rbf_kernel(u, train_u, lengthscale, outputscale)  # (p, B, m)
    return (constant.unsqueeze(-1) + (k @ alpha.unsqueeze(-1)).squeeze(-1)).T


def posterior_mean_weights(
    model: BatchIndependentExactGP, likelihood: gpytorch.likelihoods.GaussianLikelihood
) -> dict[str, Tensor]:
    """Extracts hyperparameters and Cholesky-solves ``alpha`` for :func:`rbf_posterior_mean`.

    Returns:
        ``train_inputs (m, d)``, ``lengthscale (p, d)``, ``outputscale (p,)``, ``constant (p,)``,
        ``noise (p,)``, ``alpha (p, m)``.
    """
    with torch.no_grad():
        train_u = model.train_inputs[0][0]
        kernel = model.covar_module
        weights = {
            "train_inputs": train_u.clone(),
            "lengthscale": kernel.base_kernel.lengthscale.reshape(-1, train_u.shape[-1]).clone(),
            "outputscale": kernel.outputscale.reshape(-1).clone(),
            "constant": model.mean_module.constant.reshape(-1).clone(),
            "noise": likelihood.noise.reshape(-1).clone(),
        }
        gram = rbf_kernel(train_u, train_u, weights["lengthscale"], weights["outputscale"])
        gram = gram + torch.diag_embed(weights["noise"].unsqueeze(-1).expand(-1, train_u.shape[0]))
        chol = cholesky_with_jitter(gram, "check the GP hyperparameters")
        residual = (model.train_targets - weights["constant"].unsqueeze(-1)).unsqueeze(-1)
        weights["alpha"] = torch.cholesky_solve(residual, chol).squeeze(-1)
    return weights
