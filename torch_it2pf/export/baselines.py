"""Exported Table I baselines: the neural network and GP regression as scriptable modules.

Both z-score their input features (positions, or positions with causal backward-difference
velocity and acceleration, :mod:`torch_it2pf.baselines._features`) and map them to outputs; the
streaming state is ``(x_prev (B, n), v_prev (B, n), count (B,) int64)`` of the backward
difference, carried (and ignored) for position features too, so every exported model has the same
``step`` signature.
"""

import copy

import torch
from torch import Tensor

from torch_it2pf.baselines import backward_difference_step, rbf_posterior_mean

from ._metadata import ExportMetadata
from .base import Predictor

__all__ = ["GPRegressionPredictor", "NeuralNetworkPredictor"]


class _BaselinePredictor(Predictor):
    """Feature construction and the streaming loop shared by the baselines."""

    features: str
    kinematic: bool
    METADATA_ATTRIBUTES = ("features",)

    def __init__(
        self,
        model,
        meta: ExportMetadata,
        output_shift: Tensor,
        output_scale: Tensor,
        output_scaling: str,
    ) -> None:
        n = model.n_inputs
        super().__init__(
            meta,
            model.dt,
            model.feature_mean[:n],
            model.feature_std[:n],
            output_shift,
            output_scale,
            output_scaling,
        )
        self.features = model.config.features
        self.kinematic = self.features == "kinematic"
        self.state_names = ["x_prev", "v_prev", "count"]
        self.register_buffer("feature_mean", model.feature_mean.detach().clone())
        self.register_buffer("feature_std", model.feature_std.detach().clone())

    def _predict_scaled(self, z: Tensor) -> Tensor:
        """``(N, p)`` outputs from z-scored features ``z (N, d)``."""
        raise NotImplementedError

    def _state_shapes(self, batch: int) -> list[list[int]]:
        return [[batch, self.n_inputs], [batch, self.n_inputs], [batch]]

    def forward(self, x: Tensor) -> Tensor:
        """Predictions ``(B, T, p)`` of ``B`` sequences ``x (B, T, n)``."""
        self._check_sequence(x)
        batch, steps = x.size(0), x.size(1)
        features = x
        if self.kinematic:
            v = torch.zeros_like(x)
            a = torch.zeros_like(x)
            if steps > 1:
                v[:, 1:] = (x[:, 1:] - x[:, :-1]) / self.dt
            if steps > 2:
                a[:, 2:] = (v[:, 2:] - v[:, 1:-1]) / self.dt
            features = torch.cat([x, v, a], dim=-1)
        z = (features.reshape(batch * steps, -1) - self.feature_mean) / self.feature_std
        return self._predict_scaled(z).reshape(batch, steps, -1)

    @torch.jit.export
    def init_state(self, batch: int) -> tuple[Tensor, Tensor, Tensor]:
        """State of ``batch`` streams before their first sample."""
        self._check_batch(batch)
        zeros = self.input_mean.new_zeros([batch, self.n_inputs])
        count = torch.zeros([batch], dtype=torch.int64, device=zeros.device)
        return zeros, zeros.clone(), count

    @torch.jit.export
    def step(
        self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]
    ) -> tuple[Tensor, tuple[Tensor, Tensor, Tensor]]:
        """One streaming step ``x_t (B, n) -> y_t (B, p)``; equals ``forward`` sample by sample."""
        self._check_step(x_t, state)
        v_t, a_t, count = backward_difference_step(x_t, state[0], state[1], state[2], self.dt)
        features = x_t
        if self.kinematic:
            features = torch.cat([x_t, v_t, a_t], dim=-1)
        y_t = self._predict_scaled((features - self.feature_mean) / self.feature_std)
        return y_t, (x_t, v_t, count)


class NeuralNetworkPredictor(_BaselinePredictor):
    """A fitted :class:`~torch_it2pf.baselines.NeuralNetworkRegressor`.

    ``output_scaling = "minmax"``: ``y = output_shift + output_scale * (s - low) / (high - low)``
    for the network's sigmoid output ``s``, with ``output_shift``/``output_scale`` the training
    targets' minimum and range and ``target_low``, ``target_high`` the scaled target range.
    """

    target_low: float
    target_high: float

    def __init__(self, model, meta: ExportMetadata) -> None:
        super().__init__(model, meta, model.target_min, model.target_span, "minmax")
        self.target_low, self.target_high = (float(v) for v in model.config.target_range)
        self.network = copy.deepcopy(model.network).eval()

    def _predict_scaled(self, z: Tensor) -> Tensor:
        span = self.target_high - self.target_low
        return self.output_shift + (self.network(z) - self.target_low) * self.output_scale / span


class GPRegressionPredictor(_BaselinePredictor):
    """A fitted :class:`~torch_it2pf.baselines.GPRegressor` (posterior mean only)."""

    batch_rows: int

    def __init__(self, model, meta: ExportMetadata) -> None:
        super().__init__(model, meta, model.target_mean, model.target_std, "zscore")
        self.batch_rows = int(model.config.predict_batch_size)
        for name in ("train_inputs", "lengthscale", "outputscale", "constant", "alpha"):
            self.register_buffer(name, getattr(model, name).detach().clone())

    def _predict_scaled(self, z: Tensor) -> Tensor:
        parts: list[Tensor] = []
        for start in range(0, z.size(0), self.batch_rows):
            parts.append(
                rbf_posterior_mean(
                    z[start : start + self.batch_rows],
                    self.train_inputs,
                    self.lengthscale,
                    self.outputscale,
                    self.constant,
                    self.alpha,
                )
            )
        return self.output_shift + self.output_scale * torch.cat(parts, dim=0)
