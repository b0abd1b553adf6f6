"""The regressor interface shared by the baselines (and the GP-IT2PFL model).

A regressor maps leader-limb samples ``x (N, n)`` to assisted-limb samples ``y (N, p)``:
``fit(x, y, dt, episode_index)``, ``predict(x, dt, episode_index)``, streaming
``init_state(batch_size)`` / ``step(x_t, state)``, ``save(path)`` / ``load(path)``. The base class
validates inputs, builds the features (:mod:`._features`), z-scores them with statistics from the
training data, and saves/loads everything registered as a parameter or buffer. A subclass sets
``kind`` and ``config_class`` and implements ``_build``, ``_fit_scaled`` and ``_predict_scaled``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import ClassVar, Self

import torch
from torch import Tensor, nn

from .._checkpoint import restore_module, save_checkpoint
from .._validation import (
    as_float_tensor,
    check_matrix,
    resolve_dtype,
    validate_fit_data,
    validate_predict_data,
)
from ..protocol import Prediction, point_prediction
from ._features import (
    FEATURE_KINDS,
    backward_difference_step,
    build_features,
    feature_dim,
    init_feature_state,
)

__all__ = ["BaseRegressor", "RegressorConfig"]


@dataclasses.dataclass
class RegressorConfig:
    """Fields every regressor config has.

    Attributes:
        features: ``"position"`` (x only, as the paper's baselines) or ``"kinematic"`` (x, v, a).
        dtype: ``"float64"`` or ``"float32"``; inputs are converted to it.
        seed: seeds every random choice of ``fit`` (initialisation, subsets, splits).
        progress: show a tqdm progress bar while fitting.
    """

    features: str = "position"
    dtype: str = "float64"
    seed: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        if self.features not in FEATURE_KINDS:
            raise ValueError(
                f"features must be one of {list(FEATURE_KINDS)}, got {self.features!r}"
            )
        resolve_dtype(self.dtype)
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {self.seed!r}")


class BaseRegressor(nn.Module):
    """Common machinery; see the module docstring."""

    kind: ClassVar[str]
    config_class: ClassVar[type[RegressorConfig]]
    has_interval: ClassVar[bool] = False

    def __init__(self, config: RegressorConfig | None = None) -> None:
        super().__init__()
        config = self.config_class() if config is None else config
        if not isinstance(config, self.config_class):
            raise ValueError(
                f"config must be a {self.config_class.__name__}, got {type(config).__name__}"
            )
        self.config = config
        self.dtype_ = resolve_dtype(config.dtype)
        self.n_inputs: int | None = None
        self.n_outputs: int | None = None
        self.dt: float | None = None
        #: JSON-serialisable facts about the data (feature names, fps, workspace bounds); saved
        #: with the checkpoint and carried into exported modules.
        self.metadata: dict = {}

    def _build(self, n_features: int, n_outputs: int, extra: dict) -> None:
        """Registers the subclass's parameters and buffers (shapes only)."""
        raise NotImplementedError

    def _model_extra(self, n_samples: int) -> dict:
        """Subclass-specific dims fixed at fit time from ``n_samples``; saved in the checkpoint."""
        return {}

    def _fit_scaled(self, z: Tensor, y: Tensor, episode_index: Tensor) -> None:
        """Fits on z-scored features ``z (N, d)`` and raw targets ``y (N, p)``."""
        raise NotImplementedError

    def _predict_scaled(self, z: Tensor) -> Tensor:
        """Predicts ``y (N, p)`` in target units from z-scored features ``z (N, d)``."""
        raise NotImplementedError

    def _allocate(self, n_inputs: int, n_outputs: int, dt: float, extra: dict) -> None:
        self.n_inputs, self.n_outputs, self.dt = n_inputs, n_outputs, dt
        self.extra_ = dict(extra)
        n_features = feature_dim(self.config.features, n_inputs)
        self.register_buffer("feature_mean", torch.zeros(n_features, dtype=self.dtype_))
        self.register_buffer("feature_std", torch.ones(n_features, dtype=self.dtype_))
        self._build(n_features, n_outputs, extra)

    def _require_fitted(self) -> None:
        if self.n_inputs is None:
            raise RuntimeError(f"{type(self).__name__} is not fitted; call fit() first")

    def _scale(self, features: Tensor) -> Tensor:
        return (features - self.feature_mean) / self.feature_std

    def fit(self, x: object, y: object, dt: float, episode_index: object = None) -> Self:
        """Fits the model.

        Args:
            x: ``(N, n)`` leader-limb samples (tensor or array).
            y: ``(N, p)`` assisted-limb samples.
            dt: sample time in s.
            episode_index: ``(N,)`` int episode ids, episodes contiguous; ``None`` = one episode.

        Returns:
            ``self``.
        """
        x_t, y_t, dt, episodes = validate_fit_data(x, y, dt, episode_index, self.dtype_)
        features = build_features(x_t, dt, episodes, self.config.features)
        self._allocate(x_t.shape[1], y_t.shape[1], dt, self._model_extra(x_t.shape[0]))
        std = features.std(dim=0)
        # Raw columns are non-constant (checked); a derived feature may be, e.g. a = 0 for a ramp.
        self.feature_std.copy_(torch.where(std > 0, std, torch.ones_like(std)))
        self.feature_mean.copy_(features.mean(dim=0))
        self._fit_scaled(self._scale(features), y_t, episodes)
        return self

    @torch.no_grad()
    def predict(
        self,
        x: object,
        dt: float,
        episode_index: object = None,
        *,
        causal: bool | None = None,
        details: bool = False,
    ) -> Tensor | Prediction:
        """Predicts ``(N, p)`` assisted-limb samples from ``x (N, n)`` (args as in :meth:`fit`).

        Args:
            causal: the features are causal either way (backward differences); ``False``, an
                offline (look-ahead) estimate, does not exist for these models.
            details: return a :class:`~torch_it2pf.protocol.Prediction` (interval ``[y, y]``,
                no firing bounds), as every registry model does.
        """
        self._require_fitted()
        if causal is False:
            raise ValueError(
                f"{type(self).__name__} has only causal features; causal=False "
                "(offline derivatives) applies to GP-IT2PFL"
            )
        x_t, dt, episodes = validate_predict_data(x, dt, episode_index, self.n_inputs, self.dtype_)
        device = self.feature_mean.device
        features = build_features(x_t.to(device), dt, episodes.to(device), self.config.features)
        y = self._predict_scaled(self._scale(features))
        return point_prediction(y) if details else y

    def init_state(self, batch_size: int) -> dict[str, Tensor]:
        """Streaming state for ``batch_size`` independent streams (empty for position features)."""
        self._require_fitted()
        return init_feature_state(
            batch_size, self.n_inputs, self.config.features, self.dtype_, self.feature_mean.device
        )

    @torch.no_grad()
    def step(self, x_t: object, state: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        """One streaming step, sampled at the fitted ``dt``.

        Args:
            x_t: ``(B, n)`` current leader-limb samples.
            state: from :meth:`init_state` or the previous step.

        Returns:
            ``(y_t (B, p), new_state)``; stepping through an episode equals :meth:`predict` on it.
        """
        self._require_fitted()
        x_t = as_float_tensor(x_t, "x_t", self.dtype_).to(self.feature_mean.device)
        check_matrix(x_t, "x_t", n_columns=self.n_inputs)
        expected = init_feature_state(
            x_t.shape[0], self.n_inputs, self.config.features, self.dtype_
        )
        if set(state) != set(expected) or any(
            state[k].shape != v.shape for k, v in expected.items()
        ):
            raise ValueError(
                f"state does not match a batch of {x_t.shape[0]}: expected keys and "
                f"shapes { ({k: tuple(v.shape) for k, v in expected.items()}) }"
            )
        if not state:
            return self._predict_scaled(self._scale(x_t)), {}
        v_t, a_t, count = backward_difference_step(
            x_t, state["x_prev"], state["v_prev"], state["count"], self.dt
        )
        y_t = self._predict_scaled(self._scale(torch.cat([x_t, v_t, a_t], dim=-1)))
        return y_t, {"x_prev": x_t, "v_prev": v_t, "count": count}

    def step_details(
        self, x_t: object, state: dict[str, Tensor]
    ) -> tuple[Prediction, dict[str, Tensor]]:
        """:meth:`step` as a :class:`~torch_it2pf.protocol.Prediction` (interval ``[y, y]``)."""
        y_t, state = self.step(x_t, state)
        return point_prediction(y_t), state

    def save(self, path: str | Path) -> Path:
        """Writes ``model.safetensors`` and ``config.json`` into directory ``path``."""
        self._require_fitted()
        extra = {
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "dt": self.dt,
            "metadata": self.metadata,
            **self.extra_,
        }
        return save_checkpoint(
            path, self.kind, dataclasses.asdict(self.config), dict(self.state_dict()), extra
        )

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """Restores a model written by :meth:`save`; raises ``CheckpointError`` if it cannot."""

        def build(config: dict, extra: dict) -> Self:
            model = cls(cls.config_class(**config))
            rest = {
                k: v
                for k, v in extra.items()
                if k not in ("n_inputs", "n_outputs", "dt", "metadata")
            }
            model._allocate(
                int(extra["n_inputs"]), int(extra["n_outputs"]), float(extra["dt"]), rest
            )
            return model

        return restore_module(path, cls.kind, build)
