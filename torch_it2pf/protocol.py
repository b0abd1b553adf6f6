"""The interface every registry model shares: fit, batch and streaming prediction, checkpoints.

GP-IT2PFL (and its ablations) and the Table I baselines all satisfy :class:`Regressor`, so
callers (training, evaluation, export, assistance) use one set of calls and never branch on the
model class. Shapes: ``x (N, n)`` leader samples, ``y (N, p)`` assisted-limb samples, ``dt`` the
sample time in s, ``episode_index (N,)`` contiguous episode ids (derivatives restart at each).

``predict(..., details=True)`` and ``step_details`` return a :class:`Prediction`; for models
without a type-2 interval (``has_interval`` False) its interval is ``[y, y]`` and its firing
bounds and rule outputs are empty, ``(N, 0)`` and ``(N, p, 0)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Protocol, Self, runtime_checkable

from torch import Tensor

__all__ = ["Prediction", "Regressor", "point_prediction"]


class Prediction(NamedTuple):
    """Everything ``predict(..., details=True)`` returns, in output units.

    Attributes:
        y: ``(N, p)`` crisp prediction (eq 23).
        y_lower: ``(N, p)`` left end of the type-reduced interval (eq 21).
        y_upper: ``(N, p)`` right end (eq 22).
        firing_lower: ``(N, l)`` lower membership grades (LMF, eq 19).
        firing_upper: ``(N, l)`` upper membership grades (UMF, eq 19).
        rule_outputs: ``(N, p, l)`` consequent of every rule, y^j = H^j Z_i (eq 11).
    """

    y: Tensor
    y_lower: Tensor
    y_upper: Tensor
    firing_lower: Tensor
    firing_upper: Tensor
    rule_outputs: Tensor


def point_prediction(y: Tensor) -> Prediction:
    """The :class:`Prediction` of a model without rules: interval ``[y, y]``, no firing."""
    empty = y.new_zeros(y.shape[0], 0)
    return Prediction(y, y, y, empty, empty, y.new_zeros(*y.shape, 0))


@runtime_checkable
class Regressor(Protocol):
    """What every registry model provides (see the module docstring)."""

    kind: str
    #: whether :class:`Prediction` holds a type-reduced interval and firing bounds
    has_interval: bool
    n_inputs: int | None
    n_outputs: int | None
    dt: float | None
    metadata: dict

    def fit(self, x: object, y: object, dt: float, episode_index: object = None) -> Self: ...

    def predict(
        self,
        x: object,
        dt: float,
        episode_index: object = None,
        *,
        causal: bool | None = None,
        details: bool = False,
    ) -> Tensor | Prediction: ...

    def init_state(self, batch_size: int) -> object: ...

    def step(self, x_t: object, state: object) -> tuple[Tensor, object]: ...

    def step_details(self, x_t: object, state: object) -> tuple[Prediction, object]: ...

    def save(self, path: str | Path) -> Path: ...
