"""Exported GP-IT2PFL (and its ablations): the model's own inference module behind the
:class:`~torch_it2pf.export.base.Predictor` interface.

The computation is :class:`torch_it2pf.models.FuzzyInference`, the one forward path that the
eager ``predict`` / ``step`` run too; this module adds the input checks, the ``(B, T, n)``
sequence layout and the metadata attributes of every exported predictor.

Streaming state: ``(mean (B, n, 3), cov (B, n, 3, 3), started (B,) bool)`` of the derivative
filter (eq 7); ``init_state`` gives ``started = False`` and the first ``step`` of a stream
initialises its filter on that sample, as the eager ``GPIT2PFL.step`` does.
"""

import copy

import torch
from torch import Tensor

from ._metadata import ExportMetadata
from .base import Predictor

__all__ = ["FuzzyPredictor"]


class FuzzyPredictor(Predictor):
    """A fitted :class:`~torch_it2pf.models.GPIT2PFL` as a scriptable module.

    Besides the :class:`~torch_it2pf.export.base.Predictor` interface it has
    ``forward_details(x (B, T, n)) -> (y, y_l, y_r, lower, upper)`` and
    ``step_details(x_t (B, n), state) -> (y_t, y_l, y_r, lower, upper, state)``: the crisp output
    (eq 23), the type-reduced interval (eq 21-22) in output units, ``(.., p)`` each, and the
    firing bounds LMF/UMF of every rule (eq 19), ``(.., l)`` each. Attributes ``n_rules``,
    ``membership`` (``"gp"`` or ``"type1"``), ``regressor``, ``type_reducer``, ``chi``,
    ``input_margin`` / ``output_margin`` (0 when the saturation is off), the buffer
    ``centers`` (``(l, n)`` rule centres in z-score units), and the inference module ``core``.

    Args:
        model: a fitted ``GPIT2PFL``.
        meta: from :func:`~torch_it2pf.export._metadata.collect_metadata`.
    """

    n_rules: int
    membership: str
    regressor: str
    type_reducer: str
    chi: float
    input_margin: float
    output_margin: float
    #: Attributes that describe the model (kept by ``torch.jit.freeze``).
    METADATA_ATTRIBUTES = (
        "n_rules",
        "membership",
        "regressor",
        "type_reducer",
        "chi",
        "input_margin",
        "output_margin",
    )

    def __init__(self, model, meta: ExportMetadata) -> None:
        cfg = model.config
        super().__init__(
            meta,
            model.dt,
            model.input_scaler.mean,
            model.input_scaler.std,
            model.output_mean,
            model.output_std,
            "zscore" if cfg.scale_outputs else "none",
        )
        self.core = copy.deepcopy(model.inference())
        self.n_rules = self.core.n_rules
        self.membership, self.regressor, self.type_reducer = (
            cfg.membership,
            cfg.regressor,
            cfg.type_reducer,
        )
        self.chi = float(self.core.chi)
        # the rule centres (l, n) in the antecedents' weighted z-score units w * z, and w (n,),
        # for a safety monitor's distance score
        self.register_buffer("centers", self.core.centers.clone())
        self.register_buffer("antecedent_weights", self.core.antecedent_weights.clone())
        self.input_margin = float(cfg.input_margin or 0.0)
        self.output_margin = float(cfg.output_margin or 0.0)
        self.state_names = ["mean", "cov", "started"]

    def _state_shapes(self, batch: int) -> list[list[int]]:
        n = self.n_inputs
        return [[batch, n, 3], [batch, n, 3, 3], [batch]]

    @torch.jit.export
    def forward_details(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``(y, y_l, y_r)`` each ``(B, T, p)`` and ``(lower, upper)`` each ``(B, T, l)``."""
        self._check_sequence(x)
        batch, steps = x.size(0), x.size(1)
        pos, vel, acc = self.core.filter_sequences(x)
        out = self.core(pos, vel, acc)
        return (
            out[0].reshape(batch, steps, -1),
            out[1].reshape(batch, steps, -1),
            out[2].reshape(batch, steps, -1),
            out[3].reshape(batch, steps, -1),
            out[4].reshape(batch, steps, -1),
        )

    def forward(self, x: Tensor) -> Tensor:
        """Crisp predictions ``(B, T, p)`` of ``B`` sequences ``x (B, T, n)`` (eq 23)."""
        return self.forward_details(x)[0]

    @torch.jit.export
    def init_state(self, batch: int) -> tuple[Tensor, Tensor, Tensor]:
        """State of ``batch`` streams before their first sample."""
        self._check_batch(batch)
        return self.core.init_state(batch)

    @torch.jit.export
    def step_details(
        self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, tuple[Tensor, Tensor, Tensor]]:
        """One streaming step: ``(y_t, y_l, y_r)`` ``(B, p)``, ``(lower, upper)`` ``(B, l)``."""
        self._check_step(x_t, state)
        out, state = self.core.step(x_t, state)
        return out[0], out[1], out[2], out[3], out[4], state

    @torch.jit.export
    def step(
        self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]
    ) -> tuple[Tensor, tuple[Tensor, Tensor, Tensor]]:
        """One streaming step ``x_t (B, n) -> y_t (B, p)``; equals ``forward`` sample by sample."""
        out = self.step_details(x_t, state)
        return out[0], out[5]
