"""Exported GP-IT2PFL (and its ablations): rules, GP membership, type reduction (eq 6-23).

The computation is the eager model's (:meth:`torch_it2pf.models.GPIT2PFL.infer` on causal
kinematics, scaled back to output units), rewritten for a batch-1 control loop where the number
of tensor operations, not their size, sets the cost:

* GP membership (eq 18-19) from factors precomputed once (:mod:`._gp_posterior`);
* the regressor ``Z_i`` (eq 11) with all blocks in one product (:mod:`._regressor`), and the
  consequents ``H (l, p, D)`` laid out as one ``(D, p l)`` matrix, so every rule output is one
  product ``Z_i H``;
* exact type reduction by enumerating the ``2^l`` vertices for ``l <= 8`` rules when a block
  is small (``rows * 2^l <= 4096``: the streaming step; :mod:`._vertex_reduction`); the
  library's reducer otherwise and for ``km``, ``ekm``, ``soft``.

Streaming state: ``(mean (B, n, 3), cov (B, n, 3, 3), started (B,) bool)`` of the derivative
filter (eq 7); ``init_state`` gives ``started = False`` and the first ``step`` of a stream
initialises its filter on that sample, as the eager ``GPIT2PFL.step`` does.
"""

import copy

import torch
from torch import Tensor

from torch_it2pf.clustering import fcm_membership
from torch_it2pf.type_reduction import type_reduce

from ._gp_posterior import CachedGPPosterior
from ._metadata import ExportMetadata
from ._regressor import fused_polynomial_regressor
from ._vertex_reduction import MAX_VERTEX_RULES, VERTEX_BUDGET, reduce_vertices, vertex_matrix
from .base import Predictor

__all__ = ["FuzzyPredictor"]

# forward evaluates the GP membership on blocks of rows whose (l, m, rows) kernel matrix holds
# about 2**18 numbers (2 MiB in float64) so that it stays in cache: for l = 4, m = 256 and
# x (256, 50, 3), blocks of 256 rows gave about 2.1e4 samples/s, blocks of 4096 about 1e4.
_BLOCK_ELEMENTS = 2**18
_MAX_BLOCK_ROWS = 4096


class FuzzyPredictor(Predictor):
    """A fitted :class:`~torch_it2pf.models.GPIT2PFL` as a scriptable module.

    Besides the :class:`~torch_it2pf.export.base.Predictor` interface it has
    ``forward_details(x (B, T, n)) -> (y, y_l, y_r, lower, upper)`` and
    ``step_details(x_t (B, n), state) -> (y_t, y_l, y_r, lower, upper, state)``: the crisp output
    (eq 23), the type-reduced interval (eq 21-22) in output units, ``(.., p)`` each, and the
    firing bounds LMF/UMF of every rule (eq 19), ``(.., l)`` each. Attributes ``n_rules``,
    ``membership`` (``"gp"`` or ``"type1"``), ``regressor``, ``type_reducer``.

    Args:
        model: a fitted ``GPIT2PFL``.
        meta: from :func:`~torch_it2pf.export._metadata.collect_metadata`.
    """

    n_rules: int
    membership: str
    regressor: str
    type_reducer: str
    use_gp: bool
    linear: bool
    method: str
    terms: list[str]
    degree: int
    bias: bool
    chi: float
    block_rows: int
    vertex_reduction: bool
    vertex_rows: int
    #: Attributes that describe the model (kept by ``torch.jit.freeze``); the others steer the
    #: computation and are folded into constants when freezing.
    METADATA_ATTRIBUTES = ("n_rules", "membership", "regressor", "type_reducer", "chi")

    def __init__(self, model, meta: ExportMetadata) -> None:
        cfg, dtype = model.config, model.dtype_
        super().__init__(meta, model.dt, model.input_scaler.mean, model.input_scaler.std,
                         model.output_mean, model.output_std,
                         "zscore" if cfg.scale_outputs else "none")
        gp = model.membership
        self.n_rules = gp.n_rules
        self.membership, self.regressor = cfg.membership, cfg.regressor
        self.type_reducer = self.method = cfg.type_reducer
        self.use_gp, self.linear = cfg.membership == "gp", cfg.regressor == "linear"
        self.terms, self.degree, self.bias = list(cfg.terms), int(cfg.degree), bool(cfg.bias)
        self.chi = float(gp.chi.detach())
        kernel_rows = gp.n_rules * gp.chol.shape[-1] if cfg.membership == "gp" else 0
        self.block_rows = min(_MAX_BLOCK_ROWS, max(16, _BLOCK_ELEMENTS // max(1, kernel_rows)))
        self.state_names = ["mean", "cov", "started"]
        self.derivative_filter = copy.deepcopy(model.derivative_filter)
        with torch.no_grad():
            h = model.consequents()  # (l, p, D)
            self.register_buffer("consequents", h.permute(2, 1, 0).reshape(h.shape[2], -1))
            self.register_buffer("centers", gp.centers.clone())
            temperature = model.type_reducer.temperature
            self.register_buffer("temperature", gp.centers.new_zeros(()) if temperature is None
                                 else temperature.detach().to(gp.centers.device, dtype))
        self.gp = CachedGPPosterior(gp, used=cfg.membership == "gp")
        self.vertex_reduction = (cfg.type_reducer == "exact" and gp.n_rules <= MAX_VERTEX_RULES)
        vertices = vertex_matrix(min(gp.n_rules, MAX_VERTEX_RULES), dtype)
        self.vertex_rows = VERTEX_BUDGET // vertices.size(0)  # largest block reduced by vertices
        self.register_buffer("vertices", vertices.to(gp.centers.device))

    def _state_shapes(self, batch: int) -> list[list[int]]:
        n = self.n_inputs
        return [[batch, n, 3], [batch, n, 3, 3], [batch]]

    def _firing(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """LMF and UMF ``(N, l)`` at filtered z-scores ``z (N, n)`` (eq 6, 18-19)."""
        prior = fcm_membership(z, self.centers, self.chi)
        if not self.use_gp:
            return prior, prior
        return self.gp(z, prior)

    def _infer(self, pos: Tensor, vel: Tensor, acc: Tensor
               ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Crisp output, interval ``(N, p)`` and firing bounds ``(N, l)`` from kinematics."""
        if self.linear:
            reg = torch.cat([pos, torch.ones_like(pos[:, :1])], -1) if self.bias else pos
        else:
            reg = fused_polynomial_regressor(pos, vel, acc, self.degree, self.bias, self.terms)
        rules = (reg @ self.consequents).reshape(pos.size(0), self.n_outputs, self.n_rules)
        lower, upper = self._firing(pos)
        if self.vertex_reduction and pos.size(0) <= self.vertex_rows:
            y_l, y_r = reduce_vertices(rules, lower.unsqueeze(-2), upper.unsqueeze(-2),
                                       self.vertices)
        else:
            temperature: Tensor | None = None
            if self.method == "soft":
                temperature = self.temperature
            y_l, y_r = type_reduce(self.method, rules, lower.unsqueeze(-2),
                                   upper.unsqueeze(-2), temperature)
        shift, scale = self.output_shift, self.output_scale
        crisp = 0.5 * (y_l + y_r)
        return (crisp * scale + shift, y_l * scale + shift, y_r * scale + shift, lower, upper)

    @torch.jit.export
    def forward_details(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """``(y, y_l, y_r)`` each ``(B, T, p)`` and ``(lower, upper)`` each ``(B, T, l)``."""
        self._check_sequence(x)
        batch, steps = x.size(0), x.size(1)
        z = (x - self.input_mean) / self.input_std
        pos, vel, acc = self.derivative_filter.filter(z)
        rows = batch * steps
        pos, vel, acc = pos.reshape(rows, -1), vel.reshape(rows, -1), acc.reshape(rows, -1)
        parts: list[tuple[Tensor, Tensor, Tensor, Tensor, Tensor]] = []
        for start in range(0, rows, self.block_rows):
            stop = start + self.block_rows
            parts.append(self._infer(pos[start:stop], vel[start:stop], acc[start:stop]))
        out: list[Tensor] = []
        for k in range(5):
            out.append(torch.cat([part[k] for part in parts]).reshape(batch, steps, -1))
        return out[0], out[1], out[2], out[3], out[4]

    def forward(self, x: Tensor) -> Tensor:
        """Crisp predictions ``(B, T, p)`` of ``B`` sequences ``x (B, T, n)`` (eq 23)."""
        return self.forward_details(x)[0]

    @torch.jit.export
    def init_state(self, batch: int) -> tuple[Tensor, Tensor, Tensor]:
        """State of ``batch`` streams before their first sample."""
        self._check_batch(batch)
        like = self.input_mean
        n = self.n_inputs
        return (like.new_zeros([batch, n, 3]), like.new_zeros([batch, n, 3, 3]),
                torch.zeros([batch], dtype=torch.bool, device=like.device))

    @torch.jit.export
    def step_details(self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]
                     ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor,
                                tuple[Tensor, Tensor, Tensor]]:
        """One streaming step: ``(y_t, y_l, y_r)`` ``(B, p)``, ``(lower, upper)`` ``(B, l)``."""
        self._check_step(x_t, state)
        started = state[2]
        z = (x_t - self.input_mean) / self.input_std
        if bool(started.all()):
            _, _, _, mean, cov = self.derivative_filter.step(z, state[0], state[1])
        else:
            mean, cov = self.derivative_filter.init_state(z)
            if bool(started.any()):
                _, _, _, old_mean, old_cov = self.derivative_filter.step(z, state[0], state[1])
                mean = torch.where(started.reshape(-1, 1, 1), old_mean, mean)
                cov = torch.where(started.reshape(-1, 1, 1, 1), old_cov, cov)
        y, y_l, y_r, lower, upper = self._infer(mean[:, :, 0], mean[:, :, 1], mean[:, :, 2])
        return y, y_l, y_r, lower, upper, (mean, cov, torch.ones_like(started))

    @torch.jit.export
    def step(self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]
             ) -> tuple[Tensor, tuple[Tensor, Tensor, Tensor]]:
        """One streaming step ``x_t (B, n) -> y_t (B, p)``; equals ``forward`` sample by sample."""
        out = self.step_details(x_t, state)
        return out[0], out[5]
