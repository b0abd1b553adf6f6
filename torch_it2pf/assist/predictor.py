"""One causal prediction stream of a fitted model, eager or exported, in NumPy.

:class:`StreamingPredictor` wraps any model of the registry (``GPIT2PFL`` and its ablations, the
baselines) or a file ``it2pf-export`` wrote (:func:`~torch_it2pf.export.exported_program.
load_exported`: a TorchScript module, or a GP-IT2PFL streaming step as a ``torch.export``
program or AOTInductor package), and gives per control step the prediction with the two safety
scores of :mod:`torch_it2pf.assist.monitor`:

* GP-IT2PFL, eager or exported: ``step_details`` gives the type-reduced interval (eq 21-22)
  with the prediction (all run the model's one inference module);
* baselines (eager or exported): ``step``; no interval (width NaN).
"""

from __future__ import annotations

import json
import math
from typing import NamedTuple, cast

import numpy as np
import torch
from torch import nn

from torch_it2pf.assist.monitor import grade_weighted_distance, interval_width, zscore_distance
from torch_it2pf.export.exported_program import CompiledStep
from torch_it2pf.protocol import Regressor

__all__ = ["StepResult", "StreamingPredictor"]


class StepResult(NamedTuple):
    """Prediction ``y (p,)`` and the scores of one step (``width`` NaN without an interval)."""

    y: np.ndarray
    distance: float
    width: float


class StreamingPredictor:
    """Streams a fitted model one sample at a time (batch of one).

    Args:
        model: a fitted registry model, a ``torch.jit.ScriptModule`` exported from one, or a
            :class:`~torch_it2pf.export.exported_program.CompiledStep` (batch 1).

    Attributes:
        n_inputs, n_outputs: widths ``n``, ``p``.
        dt: the fitted sample time (s).
        metadata: the model's ``metadata`` dict (feature names, workspace, dataset, split).
        has_interval: whether the model gives a type-reduced interval.
        exported: whether ``model`` is an exported file's module.
        kind: ``eager``, ``TorchScript``, ``torch.export program`` or ``AOTInductor package``.
    """

    def __init__(self, model: nn.Module | CompiledStep) -> None:
        self.model = model
        self.exported = isinstance(model, torch.jit.ScriptModule | CompiledStep)
        self.kind = "TorchScript" if isinstance(model, torch.jit.ScriptModule) else "eager"
        if isinstance(model, CompiledStep):
            self._init_compiled(model)
        elif isinstance(model, torch.jit.ScriptModule):
            self._init_exported(model)
        elif isinstance(model, Regressor):
            model._require_fitted()
            self.n_inputs, self.n_outputs, self.dt = model.n_inputs, model.n_outputs, model.dt
            self.metadata = dict(model.metadata)
            self.has_interval = model.has_interval
            self._dtype = model.dtype_
            if self.has_interval:
                self._mean, self._std = model.input_scaler.mean, model.input_scaler.std
                core = model.inference()
                self._centers, self._chi = core.centers, float(core.chi)
                self._weights = core.antecedent_weights
                self._scale = model.output_std
            else:
                n = self.n_inputs
                self._mean, self._std = model.feature_mean[:n], model.feature_std[:n]
        else:
            raise ValueError(
                f"model must be a fitted GPIT2PFL, a baseline regressor or an "
                f"exported module (load_exported), got {type(model).__name__}"
            )
        self._state = None

    def _init_exported(self, module: torch.jit.ScriptModule) -> None:
        for name in ("init_state", "step", "input_mean", "input_std", "dt", "metadata_json"):
            if not hasattr(module, name):
                raise ValueError(
                    f"the TorchScript module has no {name!r}; export it with "
                    "torch_it2pf.export.export_model"
                )
        self.n_inputs, self.n_outputs = int(module.n_inputs), int(module.n_outputs)
        self.dt = float(module.dt)
        self.metadata = dict(json.loads(module.metadata_json).get("metadata", {}))
        self.has_interval = hasattr(module, "step_details")
        self._mean, self._std = module.input_mean, module.input_std
        self._dtype = module.input_mean.dtype
        if self.has_interval:
            self._centers, self._chi = module.centers, float(module.chi)
            # files exported before antecedent weights: every weight 1
            ones = torch.ones(self.n_inputs, dtype=cast(torch.Tensor, module.input_mean).dtype)
            self._weights = getattr(module, "antecedent_weights", ones)
            self._scale = module.output_scale

    def _init_compiled(self, step: CompiledStep) -> None:
        meta = step.metadata
        if step.batch != 1:
            raise ValueError(
                f"the exported step takes {step.batch} streams; export it with --batch 1"
            )
        self.kind = {"program": "torch.export program", "aoti": "AOTInductor package"}[step.kind]
        self.n_inputs, self.n_outputs = int(meta["n_inputs"]), int(meta["n_outputs"])
        self.dt = float(meta["dt"])
        self.metadata = dict(meta["source"].get("metadata", {}))
        self.has_interval = True
        self._dtype = step.dtype
        self._mean, self._std, self._centers, self._scale = (
            torch.tensor(meta[name], dtype=step.dtype)
            for name in ("input_mean", "input_std", "centers", "output_scale")
        )
        self._chi = float(meta["chi"])
        weights = meta.get("antecedent_weights")  # absent before antecedent weights: all 1
        self._weights = (
            torch.ones(self.n_inputs, dtype=step.dtype)
            if weights is None
            else torch.tensor(weights, dtype=step.dtype)
        )

    def reset(self) -> None:
        """Start a new stream (the derivative filter restarts at the next sample)."""
        self._state = self.model.init_state(1)

    def _distance(self, x: torch.Tensor) -> torch.Tensor:
        if self.has_interval:
            z = (x - self._mean) / self._std * self._weights
            return grade_weighted_distance(z, self._centers, self._chi)
        return zscore_distance(x, self._mean, self._std)

    @torch.no_grad()
    def step(self, x: np.ndarray | None) -> StepResult:
        """Feed the leader sample ``x (n,)``; returns the prediction and its scores.

        A missing sample (``None``) or one with a NaN or inf does not advance the stream: the
        result is all NaN, which the safety layer's ``nonfinite_hold`` turns into holding the
        last safe target, and the next finite sample continues the stream where it was.

        Raises:
            ValueError: if ``x`` has another shape than ``(n,)``.
        """
        if self._state is None:
            raise RuntimeError("call reset() before the first step")
        x = np.full(self.n_inputs, np.nan) if x is None else np.asarray(x, dtype=np.float64)
        if x.shape != (self.n_inputs,):
            raise ValueError(f"x must have shape ({self.n_inputs},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            return StepResult(np.full(self.n_outputs, np.nan), math.nan, math.nan)
        xt = torch.as_tensor(x, dtype=self._dtype).reshape(1, -1)
        width = math.nan
        if self.exported and self.has_interval:
            y, y_l, y_r, _, _, self._state = self.model.step_details(xt, self._state)
            width = float(interval_width(y_l, y_r, self._scale)[0])
        elif self.exported:  # an exported baseline has step, no step_details
            y, self._state = self.model.step(xt, self._state)
        else:
            pred, self._state = self.model.step_details(xt, self._state)
            y = pred.y
            if self.has_interval:
                width = float(interval_width(pred.y_lower, pred.y_upper, self._scale)[0])
        return StepResult(y[0].double().numpy().copy(), float(self._distance(xt)[0]), width)

    @torch.no_grad()
    def scores(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance and width scores ``(T,)`` of one whole episode ``x (T, n)`` (causal), as
        :meth:`step` would give them sample by sample."""
        xt = torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=self._dtype)
        if xt.dim() != 2 or xt.shape[1] != self.n_inputs:
            raise ValueError(f"x must have shape (T, {self.n_inputs}), got {tuple(xt.shape)}")
        distance = self._distance(xt).double().numpy()
        if not self.has_interval:
            return distance, np.full(distance.shape, np.nan)
        if isinstance(self.model, CompiledStep):  # a step only: the episode sample by sample
            state, ends = self.model.init_state(1), []
            for row in xt:
                _, y_l, y_r, _, _, state = self.model.step_details(row.unsqueeze(0), state)
                ends.append(torch.cat([y_l, y_r]))
            y_l, y_r = torch.stack(ends).unbind(1)
        elif self.exported:
            _, y_l, y_r, _, _ = self.model.forward_details(xt.unsqueeze(0))
            y_l, y_r = y_l[0], y_r[0]
        else:
            pred = self.model.predict(xt, self.dt, causal=True, details=True)
            y_l, y_r = pred.y_lower, pred.y_upper
        return distance, interval_width(y_l, y_r, self._scale).double().numpy()
