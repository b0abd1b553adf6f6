"""Membership-weighted recursive least squares with dynamic forgetting factor (paper eq 11-14).

Estimates the consequents ``H^j (p, D)`` of the l rules ``y^j = H^j Z`` (eq 11), all rules at
once, each sample weighted for rule j by its normalised firing strength ``lambda_j`` (local,
eTS-style fuzzy identification). With weight 1 the update is eq 12-14 exactly; see
:mod:`torch_it2pf.optim._rls_core` for the weighted form and the wind-up remedies:

* forgetting in proportion to the weight, ``beta_w = 1 - w (1 - beta)``: a rule that receives no
  data forgets nothing, so its P does not grow like ``beta^-t`` while it is inactive;
* a constant-trace bound ``trace(P) <= max_trace_ratio * delta * D`` (default: the prior's
  trace), against wind-up along directions the regressors never excite (the polynomial regressor
  of eq 8-10 has such directions). It never binds when ``beta = 1``, since P then only shrinks.

The estimate continues across episode boundaries: the model has one set of coefficients, and
:meth:`RLSDFF.fit` with ``state=`` resumes a previous fit.
"""

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from torch_it2pf.constraints import inverse_softplus

from ._checks import check_config, check_tensor
from ._rls_core import rls_dff_fit_loop

__all__ = ["RLSDFF", "RLSState"]


class RLSState(NamedTuple):
    """RLS estimate: coefficients ``H (l, p, D)`` and covariances ``P (l, D, D)``."""

    H: Tensor
    P: Tensor


class RLSDFF(nn.Module):
    """RLS with dynamic forgetting factor for the rule consequents (eq 12-14).

    Hyperparameters are stored raw and mapped into their domains: ``beta0 = sigmoid(raw)`` in
    ``(0, 1]``, ``beta_star = softplus(raw) >= 0``, ``delta = softplus(raw) > 0``; so gradient
    tuning through an unrolled :meth:`fit` stays valid. A closed end of a domain (``beta0 = 1``,
    ``beta_star = 0``) is an infinite raw value, whose gradient is 0: that value stays fixed.
    The paper gives no values; the defaults forget slowly (memory of >= 100 samples) and start
    from a weak prior.

    Args:
        n_rules: number of rules ``l``.
        n_features: regressor size ``D`` (``3 n^2`` for eq 11, plus a bias column if used).
        n_outputs: output size ``p``.
        beta0: floor of the forgetting factor, in ``(0, 1]``.
        beta_star: innovation gain of eq 14, ``>= 0`` (0: plain RLS, ``beta = 1``).
        delta: prior covariance scale, ``P0 = delta * I``, ``> 0``.
        max_trace_ratio: trace bound as a multiple of the prior's trace ``delta * D``, ``> 0``.
        least_squares: with ``beta* = 0``, :meth:`fit` computes the estimate by weighted least
            squares when no gradient is recorded (the same estimate, :mod:`._rls_core`); False
            runs the recursion sample by sample.
        dtype: dtype of parameters and stored state.

    Buffers ``H`` and ``P`` hold a fitted state (see :meth:`store_state`); initially the prior.
    """

    H: Tensor
    P: Tensor

    def __init__(
        self,
        n_rules: int,
        n_features: int,
        n_outputs: int,
        *,
        beta0: float = 0.99,
        beta_star: float = 1.0,
        delta: float = 1000.0,
        max_trace_ratio: float = 1.0,
        least_squares: bool = True,
        dtype: torch.dtype = torch.float64,
    ):
        super().__init__()
        check_config(n_rules, n_features, n_outputs, beta0, beta_star, delta, max_trace_ratio)
        self.n_rules, self.n_features, self.n_outputs = n_rules, n_features, n_outputs
        self.max_trace_ratio = float(max_trace_ratio)
        self.least_squares = bool(least_squares)
        logit = torch.logit(torch.tensor(beta0, dtype=torch.float64))  # +inf for beta0 = 1
        self.raw_beta0 = nn.Parameter(logit.to(dtype))
        self.raw_beta_star = nn.Parameter(inverse_softplus(float(beta_star)).to(dtype))
        self.raw_delta = nn.Parameter(inverse_softplus(float(delta)).to(dtype))
        prior = self.init_state()
        self.register_buffer("H", prior.H.detach().clone())
        self.register_buffer("P", prior.P.detach().clone())

    @property
    def beta0(self) -> Tensor:
        """Forgetting-factor floor ``beta0 = sigmoid(raw_beta0)``, 0-d."""
        return torch.sigmoid(self.raw_beta0)

    @property
    def beta_star(self) -> Tensor:
        """Innovation gain ``beta* = softplus(raw_beta_star)``, 0-d."""
        return F.softplus(self.raw_beta_star)

    @property
    def delta(self) -> Tensor:
        """Prior covariance scale ``delta = softplus(raw_delta)``, 0-d."""
        return F.softplus(self.raw_delta)

    def init_state(
        self, dtype: torch.dtype | None = None, device: torch.device | None = None
    ) -> RLSState:
        """The prior ``H0 = 0 (l, p, D)``, ``P0 = delta * I (l, D, D)``; differentiable in delta."""
        dtype = dtype or self.raw_delta.dtype
        device = device or self.raw_delta.device
        eye = torch.eye(self.n_features, dtype=dtype, device=device)
        p0 = self.delta.to(dtype) * eye.expand(self.n_rules, -1, -1)
        h0 = torch.zeros(self.n_rules, self.n_outputs, self.n_features, dtype=dtype, device=device)
        return RLSState(h0, p0)

    def _check_state(self, state: RLSState) -> None:
        l, p, d = self.n_rules, self.n_outputs, self.n_features
        check_tensor("state.H", state.H, (l, p, d), state.H.dtype)
        check_tensor("state.P", state.P, (l, d, d), state.H.dtype)

    def fit(
        self, Z: Tensor, y: Tensor, weights: Tensor, *, state: RLSState | None = None
    ) -> RLSState:
        """Run eq 12-14 over a sequence, all rules at once (compiled TorchScript loop; with
        ``beta* = 0`` and no gradient recorded, the same estimate by weighted least squares).

        Gradients flow to ``raw_beta0``, ``raw_beta_star`` and ``raw_delta`` (and to the inputs);
        the autograd graph grows with N, so differentiate through short sequences.

        Args:
            Z: regressors ``Z_i``, shape ``(N, D)``.
            y: targets ``y_i``, shape ``(N, p)``.
            weights: normalised firing strengths, shape ``(N, l)``, in ``[0, 1]``.
            state: state to continue from (default: the prior :meth:`init_state`).

        Returns:
            The final :class:`RLSState`.

        Raises:
            ValueError: on wrong shapes or dtypes, NaN/inf, or weights outside ``[0, 1]``.
        """
        if not isinstance(Z, Tensor) or Z.dim() != 2:
            raise ValueError(f"Z must be a tensor of shape (N, {self.n_features})")
        n, dtype = Z.shape[0], Z.dtype
        check_tensor("Z", Z, (n, self.n_features), dtype)
        check_tensor("y", y, (n, self.n_outputs), dtype)
        check_tensor("weights", weights, (n, self.n_rules), dtype)
        if not bool(((weights >= 0) & (weights <= 1)).all()):
            raise ValueError("weights must lie in [0, 1] (normalised firing strengths)")
        if state is None:
            state = self.init_state(dtype, Z.device)
        self._check_state(state)
        if state.H.dtype != dtype:
            raise ValueError(f"state has dtype {state.H.dtype} but Z has {dtype}")
        inv_max_trace = 1.0 / (self.max_trace_ratio * self.n_features * self.delta.to(dtype))
        beta0, beta_star = self.beta0.to(dtype), self.beta_star.to(dtype)
        h, p = rls_dff_fit_loop(
            state.H, state.P, Z, y, weights, beta0, beta_star, inv_max_trace, self.least_squares
        )
        return RLSState(h, p)

    def step(self, state: RLSState, Z: Tensor, y: Tensor, weights: Tensor) -> RLSState:
        """One update with one sample: ``Z (D,)``, ``y (p,)``, ``weights (l,)``."""
        sizes = {
            "Z": (Z, self.n_features),
            "y": (y, self.n_outputs),
            "weights": (weights, self.n_rules),
        }
        for name, (value, size) in sizes.items():
            if not isinstance(value, Tensor) or tuple(value.shape) != (size,):
                raise ValueError(f"{name} must be a tensor of shape ({size},)")
        return self.fit(Z.unsqueeze(0), y.unsqueeze(0), weights.unsqueeze(0), state=state)

    def store_state(self, state: RLSState) -> None:
        """Copy a fitted state into the ``H``/``P`` buffers (saved by ``state_dict``)."""
        self._check_state(state)
        self.H = state.H.detach().clone()
        self.P = state.P.detach().clone()

    def stored_state(self) -> RLSState:
        """The state held in the buffers."""
        return RLSState(self.H, self.P)

    def predict(self, Z: Tensor, state: RLSState | None = None) -> Tensor:
        """Rule outputs ``y^j = H^j Z`` (eq 11).

        Args:
            Z: regressors, shape ``(*batch, D)``.
            state: state to use (default: the stored buffers).

        Returns:
            Per-rule outputs, shape ``(*batch, l, p)``.
        """
        h = self.H if state is None else state.H
        if not isinstance(Z, Tensor) or Z.dim() < 1 or Z.shape[-1] != self.n_features:
            raise ValueError(f"Z must have shape (*batch, {self.n_features})")
        return torch.einsum("jpd,...d->...jp", h, Z)
