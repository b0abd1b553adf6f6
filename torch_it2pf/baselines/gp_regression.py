"""The paper's Gaussian-process regression baseline (Table I).

One independent exact GP per output dimension (GPyTorch, ``batch_shape = (p,)``): constant mean,
``ScaleKernel(RBFKernel(ard_num_dims=d))``, Gaussian likelihood, hyperparameters by Adam on the
exact marginal log-likelihood, on z-scored input features and standardised targets. An exact GP
costs O(m^3), so at most ``max_train_points`` samples (a seeded random subset) are used; N = 1e5
samples then fit as fast as N = 2000. After fitting, the posterior mean weights
``alpha = (K + sigma^2 I)^{-1} (y - c)`` are precomputed by Cholesky and prediction is plain torch
(:func:`._exact_gp.rbf_posterior_mean`, TorchScript-compatible), in batches of
``predict_batch_size`` queries. Only the mean is predicted, so ``fast_pred_var`` has no use here.

``method="sparse"`` uses every sample instead, through ``inducing_points`` inducing inputs
(SGPR, :mod:`._sparse_gp`): O(N M^2) per evaluation, N = 1e4 in seconds; the same buffers and
prediction (``benchmarks/gp_baseline.py`` compares it with the exact GP).
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import Tensor

from ._base import BaseRegressor, RegressorConfig
from ._exact_gp import posterior_mean_weights, rbf_posterior_mean, train_exact_gp
from ._sparse_gp import train_sparse_gp

__all__ = ["GP_METHODS", "GPRegressor", "GPRegressorConfig"]

#: ``exact``: exact GP on a random subset; ``sparse``: SGPR on every sample.
GP_METHODS = ("exact", "sparse")


@dataclasses.dataclass
class GPRegressorConfig(RegressorConfig):
    """Config of :class:`GPRegressor` (plus the fields of ``RegressorConfig``).

    Attributes:
        method: ``exact`` (an exact GP on a subset of ``max_train_points``) or ``sparse`` (SGPR
            conditioned on every sample through ``inducing_points`` inducing inputs,
            hyperparameters by L-BFGS on the collapsed bound of ``max_train_points`` samples, at
            most ``training_iterations`` iterations).
        max_train_points: largest training subset ``m`` (seeded random choice when N > m); for
            ``sparse``, the subset the hyperparameters are fitted on.
        inducing_points: ``M`` of the sparse GP.
        training_iterations: Adam steps on the marginal log-likelihood.
        learning_rate: Adam step size.
        min_noise: lower bound of the noise variance (of the standardised targets).
        predict_batch_size: queries per kernel evaluation in ``predict``.
    """

    method: str = "exact"
    max_train_points: int = 2000
    inducing_points: int = 256
    training_iterations: int = 100
    learning_rate: float = 0.1
    min_noise: float = 1e-4
    predict_batch_size: int = 1024

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.method not in GP_METHODS:
            raise ValueError(
                f"unknown GP regression method {self.method!r}; valid: {', '.join(GP_METHODS)}"
            )
        for name in (
            "max_train_points",
            "inducing_points",
            "training_iterations",
            "predict_batch_size",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not (self.learning_rate > 0 and math.isfinite(self.learning_rate)):
            raise ValueError(f"learning_rate must be positive, got {self.learning_rate}")
        if not self.min_noise > 0:
            raise ValueError(f"min_noise must be positive, got {self.min_noise}")


class GPRegressor(BaseRegressor):
    """Exact GP regression baseline, one ARD-RBF GP per output.

    Shapes: ``fit(x (N, n), y (N, p), dt, episode_index (N,))``, ``predict(x (N, n)) -> (N, p)``.
    ``gpytorch_fit_`` holds the trained GPyTorch ``(model, likelihood)`` after ``fit`` (not after
    ``load``: prediction does not need them).
    """

    kind = "gp_regression"
    config_class = GPRegressorConfig

    def _model_extra(self, n_samples: int) -> dict:
        cfg = self.config
        size = cfg.inducing_points if cfg.method == "sparse" else cfg.max_train_points
        return {"n_train_points": min(n_samples, size)}

    def _build(self, n_features: int, n_outputs: int, extra: dict) -> None:
        m = int(extra["n_train_points"])
        shapes = {
            "target_mean": (n_outputs,),
            "target_std": (n_outputs,),
            "train_inputs": (m, n_features),
            "lengthscale": (n_outputs, n_features),
            "outputscale": (n_outputs,),
            "constant": (n_outputs,),
            "noise": (n_outputs,),
            "alpha": (n_outputs, m),
        }
        for name, shape in shapes.items():
            self.register_buffer(name, torch.zeros(shape, dtype=self.dtype_))

    def _fit_scaled(self, z: Tensor, y: Tensor, episode_index: Tensor) -> None:
        cfg = self.config
        if cfg.method == "sparse":
            self._fit_sparse(z, y)
            return
        generator = torch.Generator().manual_seed(cfg.seed)
        m = self.train_inputs.shape[0]
        rows = torch.randperm(z.shape[0], generator=generator)[:m].sort().values
        std = y.std(dim=0)
        self.target_mean.copy_(y.mean(dim=0))
        self.target_std.copy_(torch.where(std > 0, std, torch.ones_like(std)))
        y_std = (y[rows] - self.target_mean) / self.target_std
        # GPyTorch's CG/Lanczos path (m > 800) draws random probes from the global RNG: seed it
        # locally so fits are reproducible without touching the caller's RNG.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            model, likelihood = train_exact_gp(
                z[rows],
                y_std,
                cfg.training_iterations,
                cfg.learning_rate,
                cfg.min_noise,
                cfg.progress,
            )
        for name, value in posterior_mean_weights(model, likelihood).items():
            getattr(self, name).copy_(value)
        self.gpytorch_fit_ = (model, likelihood)  # a tuple: kept out of the state_dict

    def _fit_sparse(self, z: Tensor, y: Tensor) -> None:
        cfg = self.config
        std = y.std(dim=0)
        self.target_mean.copy_(y.mean(dim=0))
        self.target_std.copy_(torch.where(std > 0, std, torch.ones_like(std)))
        y_std = (y - self.target_mean) / self.target_std
        weights = train_sparse_gp(
            z,
            y_std,
            self.train_inputs.shape[0],
            cfg.training_iterations,
            cfg.min_noise,
            cfg.seed,
            cfg.max_train_points,
        )
        for name, value in weights.items():
            getattr(self, name).copy_(value)

    def _predict_scaled(self, z: Tensor) -> Tensor:
        out = [
            rbf_posterior_mean(
                chunk,
                self.train_inputs,
                self.lengthscale,
                self.outputscale,
                self.constant,
                self.alpha,
            )
            for chunk in z.split(self.config.predict_batch_size)
        ]
        return self.target_mean + self.target_std * torch.cat(out, dim=0)
