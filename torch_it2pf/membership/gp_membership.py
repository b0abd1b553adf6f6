"""Gaussian-process interval type-2 membership functions (paper eq 15-20).

Each rule j has a GP over the z-scored input space whose prior mean is the FCM grade w_j (eq 6,
15), with a squared-exponential kernel (eq 16) and Gaussian observation noise sigma_eps (eq 17).
The posterior (eq 18) gives the lower and upper membership functions
``clamp(mean -/+ alpha * std, 0, 1)`` (eq 19-20).

What the GP observes. If the observed grades were computed by the same function, at the same
points, as the prior mean, the posterior mean would equal the prior mean. Following docs/design.md
(section 1, step 7), the m observations are the grades of the *measured* (noisy) inputs, placed at
the *filtered* inputs where the prior mean and all queries are evaluated: the GP learns how
measurement noise and filter lag perturb the grades, and its posterior standard deviation grows
away from the observed data, so the footprint of uncertainty widens out of distribution.

Hyperparameters (sigma_kappa^2, eta_kappa per rule; optionally sigma_eps) maximise the exact
marginal likelihood of GPyTorch's ``ExactMarginalLogLikelihood`` on the batched model of
:mod:`torch_it2pf.membership._gpytorch_model`, evaluated in plain torch (one batched Cholesky per
step) by Adam (the default) or L-BFGS; inference then runs on cached Cholesky factors
(:mod:`torch_it2pf.membership.posterior`), scriptable and independent of GPyTorch.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from torch_it2pf.clustering import fcm_membership
from torch_it2pf.constraints import inverse_softplus
from torch_it2pf.linalg import cholesky_with_jitter, rbf_kernel
from torch_it2pf.membership.base import MembershipLayer
from torch_it2pf.membership.posterior import interval_bounds, rbf_posterior

__all__ = ["GP_OPTIMIZERS", "GPMembership"]

#: Optimisers of the marginal likelihood: ``adam`` (the fixed number of steps the paper's
#: configs were tuned with) and ``lbfgs`` (quasi-Newton with a strong-Wolfe line search, which
#: converges in a few dozen evaluations).
GP_OPTIMIZERS = ("adam", "lbfgs")

#: Lower bound of the noise variance (GPyTorch's ``GaussianLikelihood`` default constraint).
NOISE_FLOOR = 1e-4


def _negative_mll(
    sqdist: Tensor,
    residual: Tensor,
    raw_outputscale: Tensor,
    raw_lengthscale: Tensor,
    raw_noise: Tensor,
    with_grad: bool = True,
) -> tuple[Tensor, list[Tensor]]:
    """Negative exact marginal log-likelihood per observation of ``l`` GPs, and its gradient.

    GPyTorch's ``ExactMarginalLogLikelihood`` of :class:`MembershipExactGP` (divided by m), with
    the gradient in closed form, ``d/d theta = tr((K^-1 - a a^T) dK/d theta) / (2 m)`` with
    ``a = K^-1 r``: one Cholesky factor and its inverse per evaluation, about a third of the time
    autograd through the factorisation takes.

    Args:
        sqdist: ``(m, m)`` squared distances between the observation inputs (shared by rules).
        residual: ``(l, m)`` observed grades minus the prior mean (eq 15, 17).
        raw_outputscale, raw_lengthscale, raw_noise: ``(l,)`` raw hyperparameters
            (``softplus``; the noise variance is ``softplus(raw) + 1e-4``).
        with_grad: also return the gradients (else an empty list).

    Returns:
        ``(loss (l,), [d loss / d raw_outputscale, ... / d raw_lengthscale, ... / d raw_noise])``.
    """
    m = sqdist.shape[-1]
    outputscale = F.softplus(raw_outputscale).reshape(-1, 1, 1)
    lengthscale = F.softplus(raw_lengthscale).reshape(-1, 1, 1)
    noise = F.softplus(raw_noise) + NOISE_FLOOR
    # full (l, m, m) passes are most of an evaluation besides the two factorisations: each
    # product below is written once and updated in place
    unit = torch.mul(sqdist, -0.5 / lengthscale.square()).exp_()  # exp(-d^2 / (2 eta^2))
    gram = unit * outputscale
    gram.diagonal(dim1=-2, dim2=-1).add_(noise.unsqueeze(-1))
    chol = torch.linalg.cholesky(gram)
    alpha = torch.cholesky_solve(residual.unsqueeze(-1), chol)  # (l, m, 1)
    quad = (residual * alpha.squeeze(-1)).sum(-1)
    logdet = 2.0 * torch.diagonal(chol, dim1=-2, dim2=-1).log().sum(-1)
    loss = 0.5 * (quad + logdet + m * math.log(2.0 * math.pi)) / m
    if not with_grad:
        return loss, []
    # K^-1 - a a^T, then times dK / d sigma^2 = unit (whose diagonal is 1); LAPACK's inverse is
    # column-major and exactly symmetric, so its transpose is the same matrix in row-major order
    inverse = torch.cholesky_inverse(chol).mT
    weighted = inverse.baddbmm_(alpha, alpha.transpose(-1, -2), alpha=-1.0)
    grad_noise = torch.diagonal(weighted, dim1=-2, dim2=-1).sum(-1)
    # its plain sum (d / d sigma^2) and its d^2-weighted sum (dK / d eta = sigma^2 unit d^2 /
    # eta^3): a row sum and a matrix-vector product (an (l, m^2) x (m^2, 2) product costs 5x more)
    rows = weighted.mul_(unit).reshape(weighted.shape[0], -1)
    plain, by_distance = rows.sum(-1), rows @ sqdist.reshape(-1)
    half = 0.5 / m
    grad_outputscale = half * plain * torch.sigmoid(raw_outputscale)
    grad_lengthscale = (
        half
        * outputscale.reshape(-1)
        * by_distance
        / lengthscale.reshape(-1).pow(3)
        * torch.sigmoid(raw_lengthscale)
    )
    grad_noise = half * grad_noise * torch.sigmoid(raw_noise)
    return loss, [grad_outputscale, grad_lengthscale, grad_noise]


@torch.no_grad()
def _maximise_mll(
    sqdist: Tensor,
    residual: Tensor,
    raws: list[Tensor],
    learn_noise: bool,
    n_iter: int,
    lr: float,
    optimizer: str,
) -> list[Tensor]:
    """The raw hyperparameters ``raws`` (updated in place and returned) after ``optimizer``
    on :func:`_negative_mll` (the noise only with ``learn_noise``), all in their dtype."""
    learned = raws if learn_noise else raws[:2]

    def closure() -> Tensor:
        loss, grads = _negative_mll(sqdist, residual, *raws)
        for raw, grad in zip(learned, grads, strict=False):
            raw.grad = grad
        return loss.sum()

    if optimizer == "adam":
        adam = torch.optim.Adam(learned, lr=lr)
        for _ in range(n_iter):
            closure()
            adam.step()
    else:
        lbfgs = torch.optim.LBFGS(
            learned,
            lr=1.0,
            max_iter=n_iter,
            history_size=20,
            tolerance_grad=1e-9,
            tolerance_change=1e-12,
            line_search_fn="strong_wolfe",
        )
        lbfgs.step(closure)
    return raws


class GPMembership(MembershipLayer):
    """Interval type-2 membership functions of ``l`` rules from a batched GP (eq 15-20).

    A :class:`~torch_it2pf.membership.MembershipLayer`: ``forward(z)`` returns ``(lower, upper)``
    like the other membership layers (eager mode only; exported models evaluate the posterior
    through :mod:`torch_it2pf.export`).

    Constrained hyperparameters are stored raw: ``chi = 1 + softplus(raw_chi)``,
    ``alpha = softplus(raw_alpha)``, and softplus for the kernel variance, length scale and noise
    standard deviation, so gradient tuning stays in the valid set.

    Args:
        centers: ``(l, n)`` FCM centres in z-score space (eq 5).
        chi: FCM exponent (> 1).
        alpha: confidence coefficient of eq 19.
        outputscale: initial kernel variance sigma_kappa^2.
        lengthscale: initial length scale eta_kappa (z-score units).
        noise_std: observation noise sigma_eps of eq 17.
        n_observations: m, only to size the buffers before ``load_state_dict``; :meth:`fit` sets
            it from the data.
    """

    def __init__(
        self,
        centers: Tensor,
        chi: float = 2.0,
        *,
        alpha: float = 1.96,
        outputscale: float = 0.01,
        lengthscale: float = 0.5,
        noise_std: float = 0.1,
        n_observations: int = 0,
    ):
        super().__init__()
        if centers.dim() != 2:
            raise ValueError(f"centers must be (l, n), got shape {tuple(centers.shape)}")
        if chi <= 1.0:
            raise ValueError(f"chi must be > 1, got {chi}")
        l, n = centers.shape
        like = centers.new_ones(l)
        self.register_buffer("centers", centers.clone())
        self.raw_chi = nn.Parameter(inverse_softplus(centers.new_tensor(chi - 1.0)))
        self.raw_alpha = nn.Parameter(inverse_softplus(centers.new_tensor(alpha)))
        self.raw_outputscale = nn.Parameter(inverse_softplus(like * outputscale))
        self.raw_lengthscale = nn.Parameter(inverse_softplus(like * lengthscale))
        self.raw_noise_std = nn.Parameter(inverse_softplus(like * noise_std))
        m = n_observations
        self.register_buffer("train_x", centers.new_zeros(m, n))
        self.register_buffer("observed_x", centers.new_zeros(m, n))
        self.register_buffer("chol", centers.new_zeros(l, m, m))
        self.register_buffer("weights", centers.new_zeros(l, m))

    @property
    def n_rules(self) -> int:
        return self.centers.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.centers.shape[1]

    @property
    def chi(self) -> Tensor:
        return 1.0 + F.softplus(self.raw_chi)

    @property
    def alpha(self) -> Tensor:
        return F.softplus(self.raw_alpha)

    @property
    def outputscale(self) -> Tensor:
        return F.softplus(self.raw_outputscale)

    @property
    def lengthscale(self) -> Tensor:
        return F.softplus(self.raw_lengthscale)

    @property
    def noise_std(self) -> Tensor:
        return F.softplus(self.raw_noise_std)

    def prior(self, z: Tensor) -> Tensor:
        """FCM grades mu_omega(z) (eq 6), ``(*batch, n) -> (*batch, l)``."""
        return fcm_membership(z, self.centers, self.chi)

    def fit(
        self,
        z_filtered: Tensor,
        z_measured: Tensor,
        *,
        n_observations: int = 256,
        seed: int = 0,
        learn_hyperparameters: bool = True,
        learn_noise: bool = False,
        n_iter: int = 100,
        lr: float = 0.05,
        optimizer: str = "adam",
        fit_float32: bool = False,
    ) -> GPMembership:
        """Draws the m observations (eq 17) and fits the hyperparameters by marginal likelihood.

        Args:
            z_filtered: ``(N, n)`` filtered z-scores (observation inputs Z*).
            z_measured: ``(N, n)`` measured z-scores whose grades are the observations Omega*.
            n_observations: m; all N samples are used when ``m >= N``.
            seed: seed of the random choice of observations.
            learn_hyperparameters: maximise the marginal log-likelihood over the kernel variance and
                length scale (else keep the current values, e.g. the paper's fixed ones).
            learn_noise: also learn sigma_eps (else it stays fixed, as in the paper).
            n_iter: Adam iterations on the marginal log-likelihood (for ``lbfgs``: at most this
                many iterations).
            lr: Adam learning rate.
            optimizer: one of :data:`GP_OPTIMIZERS`; ``adam`` (default) reproduces the fitted
                models of earlier releases, ``lbfgs`` reaches the likelihood's optimum in a
                fraction of the time (``benchmarks/fit.py``).
            fit_float32: iterate in float32 (``GPIT2PFLConfig.gp_fit_float32``).
        """
        if z_filtered.shape != z_measured.shape or z_filtered.dim() != 2:
            raise ValueError(
                "z_filtered and z_measured must both be (N, n) with equal shapes, got "
                f"{tuple(z_filtered.shape)} and {tuple(z_measured.shape)}"
            )
        if n_observations < 1:
            raise ValueError(f"n_observations must be >= 1, got {n_observations}")
        n_total = z_filtered.shape[0]
        generator = torch.Generator().manual_seed(seed)
        if n_observations >= n_total:
            index = torch.arange(n_total)
        else:
            index = torch.randperm(n_total, generator=generator)[:n_observations].sort().values
        with torch.no_grad():
            self.train_x = z_filtered[index].detach().clone()
            self.observed_x = z_measured[index].detach().clone()
        if learn_hyperparameters:
            self._fit_marginal_likelihood(learn_noise, n_iter, lr, optimizer, fit_float32)
        self.refresh()
        return self

    @property
    def train_y(self) -> Tensor:
        """Observed grades Omega* ``(l, m)``: the FCM grades of the measured inputs (eq 17).

        Computed from ``observed_x`` with the current chi, so tuning chi moves them consistently.
        """
        return self.prior(self.observed_x).transpose(0, 1)

    def _fit_marginal_likelihood(
        self,
        learn_noise: bool,
        n_iter: int,
        lr: float,
        optimizer: str = "adam",
        fit_float32: bool = False,
    ) -> None:
        """Maximises the batched exact marginal likelihood over the raw hyperparameters.

        The objective is GPyTorch's ``ExactMarginalLogLikelihood`` of :class:`MembershipExactGP`
        (per rule, divided by m; the same raw parameters: softplus, noise floored at 1e-4)
        with its gradient in closed form (:func:`_negative_mll`): the same iterations as through
        GPyTorch and autograd, several times faster; ``tests/test_membership.py`` checks the
        two against each other. With ``fit_float32`` the iterations run in float32 and, should a
        float32 Cholesky factor fail, again in the model's dtype.
        """
        if optimizer not in GP_OPTIMIZERS:
            raise ValueError(
                f"unknown GP optimizer {optimizer!r}; valid: {', '.join(GP_OPTIMIZERS)}"
            )
        with torch.no_grad():
            residual = self.train_y - self.prior(self.train_x).transpose(0, 1)  # (l, m)
            sqdist = torch.cdist(self.train_x, self.train_x).square()
            raws = [
                inverse_softplus(self.outputscale.detach()).clone(),
                inverse_softplus(self.lengthscale.detach()).clone(),
                inverse_softplus(self.noise_std.detach().pow(2) - NOISE_FLOOR).clone(),
            ]

        def maximise(dtype: torch.dtype) -> list[Tensor]:
            start = [raw.to(dtype) for raw in raws]  # copies unless the dtype is theirs
            return _maximise_mll(
                sqdist.to(dtype), residual.to(dtype), start, learn_noise, n_iter, lr, optimizer
            )

        if fit_float32 and residual.dtype != torch.float32:
            try:
                fitted = maximise(torch.float32)
            except torch.linalg.LinAlgError:  # an ill-conditioned kernel: the model's dtype
                fitted = maximise(residual.dtype)
        else:
            fitted = maximise(residual.dtype)
        with torch.no_grad():
            raw_os, raw_ell, raw_noise = (raw.to(residual.dtype) for raw in fitted)
            self.raw_outputscale.copy_(inverse_softplus(F.softplus(raw_os)))
            self.raw_lengthscale.copy_(inverse_softplus(F.softplus(raw_ell)))
            noise_std = (F.softplus(raw_noise) + NOISE_FLOOR).sqrt()
            self.raw_noise_std.copy_(inverse_softplus(noise_std))

    def marginal_log_likelihood(self) -> Tensor:
        """``(l,)`` exact marginal log-likelihood per observation of every rule's GP at the
        current hyperparameters (the quantity the fit maximises)."""
        with torch.no_grad():
            residual = self.train_y - self.prior(self.train_x).transpose(0, 1)
            raw_noise = inverse_softplus(self.noise_std.pow(2) - NOISE_FLOOR)
            sqdist = torch.cdist(self.train_x, self.train_x).square()
            return -_negative_mll(
                sqdist,
                residual,
                self.raw_outputscale,
                self.raw_lengthscale,
                raw_noise,
                with_grad=False,
            )[0]

    def factorize(self) -> tuple[Tensor, Tensor]:
        """Cholesky factor of ``K + sigma_eps^2 I`` and the posterior weights, differentiably.

        Returns:
            ``(chol (l, m, m), weights (l, m))`` with
            ``weights = (K + sigma_eps^2 I)^-1 (Omega* - mu(Z*))`` (eq 18).
        """
        if self.train_x.shape[0] == 0:
            raise ValueError("GPMembership has no observations: call fit() first")
        gram = rbf_kernel(self.train_x, self.train_x, self.lengthscale, self.outputscale)
        eye = torch.eye(gram.shape[-1], dtype=gram.dtype, device=gram.device)
        gram = gram + self.noise_std.pow(2).reshape(-1, 1, 1) * eye
        chol = cholesky_with_jitter(gram, "check the kernel hyperparameters")
        residual = self.train_y - self.prior(self.train_x).transpose(0, 1)
        weights = torch.cholesky_solve(residual.unsqueeze(-1), chol).squeeze(-1)
        return chol, weights

    def refresh(self) -> None:
        """Recomputes the cached factors after the hyperparameters changed."""
        with torch.no_grad():
            chol, weights = self.factorize()
        self.chol = chol
        self.weights = weights

    def posterior(self, z: Tensor, *, refactorize: bool = False) -> tuple[Tensor, Tensor]:
        """Posterior mean and std of every rule's grade (eq 18).

        Args:
            z: ``(*batch, n)`` filtered z-scores.
            refactorize: recompute the factors from the current hyperparameters, so gradients
                reach the kernel parameters (tuning); otherwise use the cached ones (inference).

        Returns:
            ``(mean, std)`` each ``(*batch, l)``.
        """
        chol, weights = self.factorize() if refactorize else (self.chol, self.weights)
        flat = z.reshape(-1, z.shape[-1])
        correction, std = rbf_posterior(
            flat, self.train_x, chol, weights, self.outputscale, self.lengthscale
        )
        mean = self.prior(flat) + correction
        shape = z.shape[:-1] + (self.n_rules,)
        return mean.reshape(shape), std.reshape(shape)

    def forward(self, z: Tensor, refactorize: bool = False) -> tuple[Tensor, Tensor]:
        """Lower and upper membership functions (eq 19-20), each ``(*batch, l)``."""
        mean, std = self.posterior(z, refactorize=refactorize)
        return interval_bounds(mean, std, self.alpha)
