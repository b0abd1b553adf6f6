"""The GPyTorch model used to fit the membership GPs' hyperparameters (eq 15-17)."""

from __future__ import annotations

import gpytorch
import torch
from torch import Tensor

from torch_it2pf.clustering import fcm_membership

__all__ = ["FCMPriorMean", "MembershipExactGP"]


class FCMPriorMean(gpytorch.means.Mean):
    """Prior mean mu_omega of eq 15: the FCM grade of rule j (eq 6), batched over rules.

    Args:
        centers: ``(l, n)`` cluster centres in z-score space.
        chi: FCM exponent (> 1).
    """

    def __init__(self, centers: Tensor, chi: float):
        super().__init__()
        self.register_buffer("centers", centers)
        self.chi = float(chi)

    def forward(self, x: Tensor) -> Tensor:
        """``x``: ``(l, M, n)`` inputs of the l batched GPs; returns ``(l, M)``: rule j's grade."""
        grades = fcm_membership(x, self.centers, self.chi)  # (l, M, l)
        return torch.diagonal(grades, dim1=0, dim2=-1).transpose(0, 1)


class MembershipExactGP(gpytorch.models.ExactGP):
    """One exact GP per rule (``batch_shape = (l,)``), RBF kernel (eq 16), Gaussian noise (eq 17).

    Args:
        train_x: ``(l, m, n)`` observation inputs (the same points for every rule, expanded).
        train_y: ``(l, m)`` observed membership grades Omega*_j.
        centers: ``(l, n)`` FCM centres of the prior mean.
        chi: FCM exponent.
        likelihood: a ``GaussianLikelihood`` with ``batch_shape = (l,)``.
    """

    def __init__(
        self,
        train_x: Tensor,
        train_y: Tensor,
        centers: Tensor,
        chi: float,
        likelihood: gpytorch.likelihoods.GaussianLikelihood,
    ):
        super().__init__(train_x, train_y, likelihood)
        batch = torch.Size([centers.shape[0]])
        self.mean_module = FCMPriorMean(centers, chi)
        self.covar_module = gpytorch.kernels.ScaleKernel(
            gpytorch.kernels.RBFKernel(batch_shape=batch), batch_shape=batch
        )

    def forward(self, x: Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))
