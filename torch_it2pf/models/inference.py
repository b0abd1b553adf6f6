"""The one forward path of GP-IT2PFL: a scriptable module built from a fitted model.

:class:`FuzzyInference` maps causal kinematics to the prediction (eq 6-23) and is what every
caller runs: the eager ``GPIT2PFL.predict`` / ``step``, the exported TorchScript predictor,
closed-loop assistance and gradient tuning. Tuning substitutes differentiable tensors for the
buffers (:func:`inference_tensors` with ``refactorize=True`` and re-fitted consequents, through
``torch.func.functional_call``), so it differentiates this very code.

Per block of rows (chosen so that the ``(l, m, rows)`` GP kernel stays in cache):

1. consequent inputs ``(z, v, a)`` saturated at the training support when ``input_margin`` is
   set (:mod:`torch_it2pf.models.bounds`), the regressor ``Z_i`` (eq 11) and every rule output
   ``Z_i H`` as one product with ``H`` laid out ``(D, p l)``;
2. firing interval: FCM grade (eq 6) and the GP posterior band (eq 18-19) from cached factors,
   both at the antecedent-weighted position ``w * z`` when ``antecedent_weights`` is set;
3. type reduction (eq 21-22): vertex enumeration for small blocks of at most 8 rules (the
   streaming step), the library reducer otherwise; with ``fallback_quantile`` the interval moves
   towards the rules' training means where the GP variance exceeds its training level
   (:mod:`torch_it2pf.models.fallback`); it is saturated at the training output range when
   ``output_margin`` is set; crisp output (eq 23) and the output scaling undone.

Streaming state: ``(mean (B, n, 3), cov (B, n, 3, 3), started (B,) bool)`` of the derivative
filter (eq 7); ``started = False`` restarts a stream's filter on its next sample.
"""

from typing import Final

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from torch_it2pf.clustering.grade import fcm_grades_from_exponent
from torch_it2pf.filtering import DerivativeFilter
from torch_it2pf.membership.cached_posterior import (
    CachedGPPosterior,
    low_rank_variance,
    posterior_factors,
)
from torch_it2pf.models._vertex_reduction import (
    MAX_VERTEX_RULES,
    VERTEX_BUDGET,
    reduce_vertices,
    vertex_matrix,
)
from torch_it2pf.models.fallback import blend_towards_estimate
from torch_it2pf.polynomial import polynomial_regressor_core
from torch_it2pf.type_reduction import type_reduce

__all__ = [
    "FuzzyInference",
    "InferenceOutput",
    "StreamTuple",
    "inference_tensors",
    "low_rank_inference",
]

#: Streaming state ``(mean, cov, started)``.
StreamTuple = tuple[Tensor, Tensor, Tensor]
#: ``(y, y_l, y_r)`` each ``(N, p)`` in output units, ``(lower, upper)`` each ``(N, l)``, and the
#: rule outputs ``(N, p, l)`` in output units.
InferenceOutput = tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]

# Blocks of rows whose (l, m, rows) kernel matrix holds about 2**18 numbers (2 MiB in float64)
# stay in cache: for l = 4, m = 256 and x (256, 50, 3), blocks of 256 rows gave about 2.1e4
# samples/s, blocks of 4096 about 1e4.
_BLOCK_ELEMENTS = 2**18
_MAX_BLOCK_ROWS = 4096


def _saturate(x: Tensor, lower: Tensor, upper: Tensor, margin: Tensor) -> Tensor:
    """:func:`~torch_it2pf.models.bounds.soft_clamp` in five operations, the same numbers.

    Inside ``[lower, upper]`` the excess ``x - clamp(x)`` is 0 and ``tanh(0) = 0``; outside, the
    excess is ``x - upper`` (or ``-(lower - x)``), so both branches of ``soft_clamp`` are computed
    with the same roundings (``tanh`` is odd).
    """
    inside = torch.clamp(x, lower, upper)
    return torch.addcmul(inside, margin, torch.tanh((x - inside) / margin))


def _regressor_map(
    linear: bool,
    degree: int,
    bias: bool,
    terms: list[str],
    n: int,
    dtype: torch.dtype,
    device: torch.device,
) -> Tensor | None:
    """``(3 n + 1, D)`` matrix ``A`` with ``Z_i = [kin, 1] A`` (``kin`` the ``(n, 3)`` kinematics
    flattened: per input its position, velocity, acceleration) where the regressor is
    affine in the kinematics (the linear TSK regressor, the polynomial one for ``d <= 2``,
    whose block entries are ``alpha_p + z_g`` or 1), else None."""
    if not linear and degree > 2:
        return None
    basis = torch.cat(
        [
            torch.zeros(1, 3 * n, dtype=dtype, device=device),
            torch.eye(3 * n, dtype=dtype, device=device),
        ]
    ).reshape(-1, n, 3)
    if linear:
        pos = basis[..., 0]
        reg = torch.cat([pos, torch.ones_like(pos[:, :1])], -1) if bias else pos
    else:
        reg = polynomial_regressor_core(
            basis[..., 0], basis[..., 1], basis[..., 2], degree, bias, terms
        )
    return torch.cat([reg[1:] - reg[:1], reg[:1]])


def inference_tensors(
    model, consequents: Tensor | None = None, refactorize: bool = False
) -> dict[str, Tensor]:
    """Every tensor :class:`FuzzyInference` holds, computed from a fitted ``GPIT2PFL``.

    Args:
        model: a fitted :class:`~torch_it2pf.models.GPIT2PFL`.
        consequents: ``(l, p, D)`` rule consequents to use instead of the fitted ones.
        refactorize: recompute the GP factors from the current hyperparameters.

    Returns:
        ``{buffer name: tensor}``, differentiable where the inputs are (tuning).
    """
    h = model.consequents() if consequents is None else consequents
    gp = model.membership
    cfg = model.config
    temperature = model.type_reducer.temperature
    weights = h.permute(2, 1, 0).reshape(h.shape[2], -1)  # (D, p l)
    regressor_map = _regressor_map(
        cfg.regressor == "linear",
        int(cfg.degree),
        bool(cfg.bias),
        list(cfg.terms),
        int(model.n_inputs),
        weights.dtype,
        weights.device,
    )
    # Z_i H = [kin, 1] A H where Z_i is affine in kin (n, 3) flattened: A H split into its
    # (3 n, p l) kinematics rows (stored transposed) and its constant row (p l,); empty if not
    # affine
    folded = weights.new_zeros(1, 0) if regressor_map is None else regressor_map @ weights
    scale, shift = model.output_std, model.output_mean
    tensors = {
        "input_mean": model.input_scaler.mean,
        "input_std": model.input_scaler.std,
        "output_shift": shift,
        "output_scale": scale,
        # (p,): y = (y_l + y_r) / 2 (eq 23) rescaled by one addcmul
        "output_half_scale": 0.5 * scale,
        "rule_shift": shift.unsqueeze(-1),
        "rule_scale": scale.unsqueeze(-1),
        "centers": gp.centers,
        # (n,): w of the antecedents' w * z (ones without antecedent_weights; not applied then)
        "antecedent_weights": model.get_buffer("antecedent_weights")
        if cfg.antecedent_weights is not None
        else gp.centers.new_ones(gp.centers.shape[-1]),
        "chi": gp.chi.reshape(()),
        "fcm_exponent": (-1.0 / (gp.chi - 1.0)).reshape(()),
        "consequents": weights,
        "affine_weights": folded[:-1].transpose(0, 1),  # (p l, 3 n): F.linear's layout
        "affine_bias": folded[-1],
        "temperature": gp.centers.new_zeros(())
        if temperature is None
        else temperature.to(gp.centers.dtype).reshape(()),
        # (n, 3): the layout of the kinematics
        "support_lower": model.support_lower.transpose(0, 1),
        "support_upper": model.support_upper.transpose(0, 1),
        "support_margin": model.support_margin.transpose(0, 1),
        "output_lower": model.output_lower,
        "output_upper": model.output_upper,
        "output_margin": model.output_margin,
    }
    # the fallback's rule means (l, p) and reference level (models/fallback.py); empty when off
    fallback = cfg.fallback_quantile is not None
    tensors["fallback_means"] = model.fallback_means if fallback else shift.new_zeros(0, 0)
    tensors["fallback_reference"] = model.fallback_reference if fallback else shift.new_zeros(())
    factors = posterior_factors(gp, used=cfg.membership == "gp", refactorize=refactorize)
    tensors.update({f"gp.{name}": value for name, value in factors.items()})
    return tensors


class FuzzyInference(nn.Module):
    """A fitted GP-IT2PFL (or ablation) as one scriptable module; see the module docstring.

    Args:
        model: a fitted :class:`~torch_it2pf.models.GPIT2PFL`.
    """

    # Final: TorchScript compiles these as constants, so the branches on them are resolved when
    # the module is scripted (no attribute reads or branches left in the step)
    n_inputs: Final[int]
    n_outputs: Final[int]
    n_rules: Final[int]
    use_gp: Final[bool]
    linear: Final[bool]
    method: Final[str]
    terms: list[str]
    degree: Final[int]
    bias: Final[bool]
    saturate_inputs: Final[bool]
    weighted_antecedents: Final[bool]
    guard_outputs: Final[bool]
    fallback: Final[bool]
    block_rows: Final[int]
    vertex_reduction: Final[bool]
    vertex_rows: Final[int]
    affine: Final[bool]
    # the buffers (inference_tensors, vertex_matrix), typed for the type checker
    affine_bias: Tensor
    affine_weights: Tensor
    antecedent_weights: Tensor
    centers: Tensor
    chi: Tensor
    consequents: Tensor
    fcm_exponent: Tensor
    input_mean: Tensor
    input_std: Tensor
    output_half_scale: Tensor
    output_lower: Tensor
    output_margin: Tensor
    output_scale: Tensor
    output_shift: Tensor
    output_upper: Tensor
    rule_scale: Tensor
    rule_shift: Tensor
    support_lower: Tensor
    support_margin: Tensor
    support_upper: Tensor
    temperature: Tensor
    fallback_means: Tensor
    fallback_reference: Tensor
    vertices: Tensor

    def __init__(self, model) -> None:
        super().__init__()
        cfg = model.config
        self.n_inputs, self.n_outputs = int(model.n_inputs), int(model.n_outputs)
        self.n_rules = model.membership.n_rules
        self.use_gp, self.linear = cfg.membership == "gp", cfg.regressor == "linear"
        self.method = cfg.type_reducer
        self.terms, self.degree, self.bias = list(cfg.terms), int(cfg.degree), bool(cfg.bias)
        self.saturate_inputs = cfg.input_margin is not None
        self.weighted_antecedents = cfg.antecedent_weights is not None
        self.guard_outputs = cfg.output_margin is not None
        self.fallback = cfg.fallback_quantile is not None
        with torch.no_grad():
            tensors = inference_tensors(model)
        self.gp = CachedGPPosterior(model.membership, used=self.use_gp)
        for name, value in tensors.items():
            if not name.startswith("gp."):
                self.register_buffer(name, value.detach().clone())
        m = self.gp.chol.shape[-1]
        self.block_rows = min(_MAX_BLOCK_ROWS, max(16, _BLOCK_ELEMENTS // max(1, self.n_rules * m)))
        self.vertex_reduction = self.method == "exact" and self.n_rules <= MAX_VERTEX_RULES
        vertices = vertex_matrix(min(self.n_rules, MAX_VERTEX_RULES), self.centers.dtype)
        self.vertex_rows = VERTEX_BUDGET // vertices.size(-1)  # largest block reduced by vertices
        self.register_buffer("vertices", vertices.to(self.centers.device))
        self.affine = self.affine_bias.numel() > 0
        self.derivative_filter = DerivativeFilter(
            float(model.dt),
            process_noise=cfg.process_noise,
            measurement_noise=cfg.measurement_noise,
            gate=cfg.gate,
            dtype=self.centers.dtype,
        ).to(self.centers.device)

    # ------------------------------------------------------------------ rows
    def rules(self, pos: Tensor, vel: Tensor, acc: Tensor) -> Tensor:
        """Rule outputs ``(N, p, l)`` in normalised output units (eq 11)."""
        return self._rules(torch.stack([pos, vel, acc], -1))

    def _rules(self, kin: Tensor) -> Tensor:
        """Rule outputs ``(N, p, l)`` from kinematics ``kin (N, n, 3)`` (pos, vel, acc)."""
        if self.saturate_inputs:
            kin = _saturate(kin, self.support_lower, self.support_upper, self.support_margin)
        rows = kin.size(0)
        if self.affine:
            # Z_i is affine in (pos, vel, acc) here: its map is folded into H, one product
            out = F.linear(kin.reshape(rows, -1), self.affine_weights, self.affine_bias)
        else:
            reg = polynomial_regressor_core(
                kin[..., 0], kin[..., 1], kin[..., 2], self.degree, self.bias, self.terms
            )
            out = reg @ self.consequents
        return out.reshape(rows, self.n_outputs, self.n_rules)

    def firing(self, pos: Tensor) -> tuple[Tensor, Tensor]:
        """LMF and UMF ``(N, l)`` at filtered z-scores ``pos (N, n)`` (eq 6, 18-19)."""
        lower, upper = self._grades(pos)[1].unbind(0)
        return lower, upper

    def _grades(self, pos: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """FCM grades ``(N, l)``, ``[LMF; UMF]`` ``(2, N, l)`` and the GP variance ``(N, l)``
        (type-1: the grades as both bounds and as the variance) at filtered z-scores ``pos``."""
        if self.weighted_antecedents:
            pos = pos * self.antecedent_weights
        prior = fcm_grades_from_exponent(pos, self.centers, self.fcm_exponent)
        if not self.use_gp:
            return prior, prior.expand(2, -1, -1), prior
        bounds, variance = self.gp.interval(pos, prior)
        return prior, bounds, variance

    def _block(self, kin: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`forward` on one block of kinematics ``kin (N, n, 3)`` in normalised units:
        ``[y_l, y_r]`` ``(N, 2, p)`` (eq 21-22), ``[LMF; UMF]`` ``(2, N, l)`` and the rule
        outputs ``(N, p, l)``."""
        rules = self._rules(kin)
        prior, bounds, variance = self._grades(kin[..., 0])
        weights = bounds.unsqueeze(-2).unbind(0)  # lower, upper as (N, 1, l)
        if self.vertex_reduction and kin.size(0) <= self.vertex_rows:
            y_l, y_r = reduce_vertices(rules, weights[0], weights[1], self.vertices)
        else:
            temperature: Tensor | None = None
            if self.method == "soft":
                temperature = self.temperature
            y_l, y_r = type_reduce(self.method, rules, weights[0], weights[1], temperature)
        interval = torch.stack([y_l, y_r], 1)  # (N, 2, p)
        if self.fallback:
            interval = blend_towards_estimate(
                interval,
                prior,
                variance / self.gp.outputscale,
                self.fallback_means,
                self.fallback_reference,
            )
        if self.guard_outputs:
            interval = _saturate(interval, self.output_lower, self.output_upper, self.output_margin)
        return interval, bounds, rules

    def forward(self, pos: Tensor, vel: Tensor, acc: Tensor) -> InferenceOutput:
        """Prediction from filtered z-scores and their derivatives, each ``(N, n)``.

        Returns:
            ``(y, y_l, y_r)`` each ``(N, p)`` in output units (eq 21-23), ``(lower, upper)``
            each ``(N, l)`` (eq 19) and the rule outputs ``(N, p, l)`` in output units.
        """
        return self._rows(torch.stack([pos, vel, acc], -1))

    def _rows(self, kin: Tensor) -> InferenceOutput:
        """:meth:`forward` on kinematics ``kin (N, n, 3)``, in blocks of ``block_rows``.

        The outputs are rescaled and split after the blocks, each on its own, so that a caller
        needing only ``y`` (the streaming ``step``) runs none of the others: TorchScript drops
        them."""
        if kin.size(0) <= self.block_rows:
            interval, bounds, rules = self._block(kin)
        else:
            parts: list[tuple[Tensor, Tensor, Tensor]] = []
            for start in range(0, kin.size(0), self.block_rows):
                parts.append(self._block(kin[start : start + self.block_rows]))
            interval = torch.cat([part[0] for part in parts])
            bounds = torch.cat([part[1] for part in parts], 1)
            rules = torch.cat([part[2] for part in parts])
        y = torch.addcmul(self.output_shift, interval.sum(1), self.output_half_scale)  # eq 23
        ends = torch.addcmul(self.output_shift, interval, self.output_scale)  # (N, 2, p)
        return (
            y,
            ends.select(1, 0),
            ends.select(1, 1),
            bounds.select(0, 0),
            bounds.select(0, 1),
            torch.addcmul(self.rule_shift, rules, self.rule_scale),
        )

    # ------------------------------------------------------------------ sequences and streams
    @torch.jit.export
    def filter_sequences(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Causal kinematics of ``B`` sequences ``x (B, T, n)``, flattened to ``(B T, n)``."""
        z = (x - self.input_mean) / self.input_std
        pos, vel, acc = self.derivative_filter.filter(z)
        rows = x.size(0) * x.size(1)
        return pos.reshape(rows, -1), vel.reshape(rows, -1), acc.reshape(rows, -1)

    @torch.jit.export
    def init_state(self, batch: int) -> StreamTuple:
        """State of ``batch`` streams before their first sample."""
        like, n = self.input_mean, self.n_inputs
        return (
            like.new_zeros([batch, n, 3]),
            like.new_zeros([batch, n, 3, 3]),
            torch.zeros([batch], dtype=torch.bool, device=like.device),
        )

    @torch.jit.export
    def advance(self, x_t: Tensor, state: StreamTuple) -> StreamTuple:
        """Filter state after sample ``x_t (B, n)``; a stream not yet started restarts on it."""
        started = state[2]
        z = (x_t - self.input_mean) / self.input_std
        # one stream's flag is read as it is: cheaper than all() in TorchScript
        running = bool(started) if started.size(0) == 1 else bool(started.all())
        if running:  # the running streams: their all-True flags stay as they are
            _, _, _, mean, cov = self.derivative_filter.step(z, state[0], state[1])
            return mean, cov, started
        mean, cov = self.derivative_filter.init_state(z)
        if bool(started.any()):
            _, _, _, old_mean, old_cov = self.derivative_filter.step(z, state[0], state[1])
            mean = torch.where(started.reshape(-1, 1, 1), old_mean, mean)
            cov = torch.where(started.reshape(-1, 1, 1, 1), old_cov, cov)
        return mean, cov, torch.ones_like(started)

    @torch.jit.export
    def step(self, x_t: Tensor, state: StreamTuple) -> tuple[InferenceOutput, StreamTuple]:
        """One streaming step: :meth:`forward` on the advanced filter state of ``x_t (B, n)``."""
        state = self.advance(x_t, state)
        return self._rows(state[0]), state


def low_rank_inference(
    core: FuzzyInference, probes: Tensor | None = None, tolerance: float = 1e-12
) -> int:
    """On a deployed copy: ``core``'s GP variance by a rank-``r`` projection instead of the
    triangular solve (:func:`~torch_it2pf.membership.cached_posterior.low_rank_variance`);
    :func:`~torch_it2pf.export.export_model` applies it by default where it passes its check.

    Args:
        core: the inference module (e.g. an exported predictor's ``core``); changed in place.
        probes: ``(M, n)`` filtered z-scores spanning the operating region, e.g. the training
            positions ``model.features(x, dt)[0]``; default the GP's m observation inputs
            (measured on the default model: rank 37 of 256 instead of 44 with the 4000 training
            positions, predictions within 5e-11 instead of 2e-11 on held-out data).
        tolerance: the largest variance error accepted at the probes.

    Returns:
        The rank ``r`` kept (``m``: no saving, the exact solve stays).
    """
    if not core.use_gp:
        raise ValueError("low_rank_inference needs a GP membership (this model is type-1)")
    if probes is None:
        probes = core.gp.inputs[0] / core.gp.inv_lengthscale[0]
    return low_rank_variance(core.gp, probes, tolerance)
