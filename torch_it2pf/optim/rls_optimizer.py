"""RLS with dynamic forgetting factor as a ``torch.optim.Optimizer`` (paper eq 12-14).

:class:`RLSDFFOptimizer` fits the parameter of a layer that is linear in it, ``y^j = H^j Z`` with
``H (l, p, D)`` (e.g. :attr:`PolynomialOperatorLayer.consequents
<torch_it2pf.polynomial.PolynomialOperatorLayer>`, whose ``regressor`` gives ``Z``), or
``y = H Z`` with ``H (p, D)`` (e.g. the weight of ``nn.Linear(D, p, bias=False)``, one "rule").
Unlike gradient optimizers it ignores ``.grad``: :meth:`RLSDFFOptimizer.step` takes regressors,
targets and membership weights and runs the membership-weighted recursion of
:class:`~torch_it2pf.optim.RLSDFF` (the same compiled core, same weights and trace bound) one
sample after another, updating the parameter in place; without forgetting (``beta* = 0``) and
without a graph to keep, the core computes the same estimate for the whole batch at once by
weighted least squares (:mod:`torch_it2pf.optim._rls_core`). The covariances ``P`` live in the
optimizer state, so ``state_dict`` / ``load_state_dict`` continue a stream exactly, and calling
``step`` whenever a target arrives keeps adapting online.

Hyperparameters may be tensors that require grad (e.g. ``sigmoid(raw_beta0)``). With
``differentiable=True`` the recursion keeps its autograd graph: :meth:`RLSDFFOptimizer.rls_state`
returns the graph-carrying estimate (the parameter itself only receives its value), so a loss of
``layer(z, v, a, lower, upper, consequents=opt.rls_state().H)`` can be differentiated with
respect to beta0, beta* and delta (and the regressors, targets and weights) through the unrolled
steps. The graph grows with the number of samples: differentiate through short sequences.
"""

from collections.abc import Callable, Iterable

import torch
from torch import Tensor

from ._checks import check_tensor
from ._rls_core import rls_dff_fit_loop
from .global_rls import global_regressor, split_global
from .rls import RLSState

__all__ = ["RLS_MODES", "RLSDFFOptimizer"]

#: ``local``: one membership-weighted RLS per rule; ``global``: one RLS on the fuzzily weighted
#: regressor ``[lambda_1 Z, ..., lambda_l Z]`` (see :mod:`torch_it2pf.optim.global_rls`).
RLS_MODES = ("local", "global")
_HYPERPARAMETERS = ("beta0", "beta_star", "delta", "max_trace_ratio")
_Batch = tuple[Tensor, Tensor] | tuple[Tensor, Tensor, Tensor | None]


def _as_float(name: str, value: float | Tensor) -> float:
    if isinstance(value, Tensor):
        if value.numel() != 1:
            raise ValueError(
                f"{name} must be a number or a one-element tensor, got shape {tuple(value.shape)}"
            )
        return float(value.detach())
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(
            f"{name} must be a number or a one-element tensor, got {type(value).__name__}"
        )
    return float(value)


def _check_group(group: dict) -> None:
    beta0, beta_star, delta, ratio = (_as_float(k, group[k]) for k in _HYPERPARAMETERS)
    if not 0.0 < beta0 <= 1.0:
        raise ValueError(f"beta0 must be in (0, 1], got {beta0}")
    if not 0.0 <= beta_star < float("inf"):
        raise ValueError(f"beta_star must be finite and >= 0, got {beta_star}")
    if not 0.0 < delta < float("inf") or not 0.0 < ratio < float("inf"):
        raise ValueError(f"delta and max_trace_ratio must be finite and > 0, got {delta}, {ratio}")
    if group["mode"] not in RLS_MODES:
        raise ValueError(f"unknown RLS mode {group['mode']!r}; valid modes: {', '.join(RLS_MODES)}")
    if isinstance(group["max_trace_ratio"], Tensor):
        raise ValueError("max_trace_ratio must be a number (it is not differentiable)")
    for param in group["params"]:
        if param.dim() not in (2, 3) or min(param.shape) < 1 or not param.is_floating_point():
            raise ValueError(
                "RLSDFFOptimizer fits a floating parameter of shape (l, p, D) or "
                f"(p, D), got shape {tuple(param.shape)} dtype {param.dtype}"
            )


class RLSDFFOptimizer(torch.optim.Optimizer):
    """Membership-weighted RLS with dynamic forgetting factor for one linear-in-parameters tensor.

    Args:
        params: one parameter, ``H (l, p, D)`` (rule ``j`` predicts ``H^j Z``) or ``H (p, D)``
            (one rule), as an iterable or a single param group. Its current value is the
            starting estimate (0 gives :meth:`RLSDFF.fit <torch_it2pf.optim.RLSDFF.fit>`).
        beta0: floor of the forgetting factor (eq 14), in ``(0, 1]``; a float or a 0-d tensor.
        beta_star: innovation gain of eq 14, ``>= 0``; a float or a 0-d tensor.
        delta: prior covariance scale ``P0 = delta I``, ``> 0``; a float or a 0-d tensor.
        max_trace_ratio: trace bound ``trace(P) <= max_trace_ratio * delta * D``, a float > 0.
        differentiable: keep the autograd graph through the steps (see the module docstring).
        least_squares: with ``beta* = 0`` and no graph kept, fit a batch by weighted least
            squares (the recursion's estimate; the module docstring); False: the recursion.
        mode: ``"local"`` (each rule its own RLS on ``Z`` weighted by its firing strength,
            ``P (l, D, D)``) or ``"global"`` (one RLS on :func:`global_regressor` ``(N, l D)``
            with unit weights, fitting the blended output; ``P (1, l D, l D)``, the trace bound
            with ``l D`` for ``D``).

    Raises:
        ValueError: on other than exactly one parameter, a parameter not of shape ``(l, p, D)``
            or ``(p, D)``, an unknown mode, or hyperparameters outside their domains.
    """

    def __init__(
        self,
        params: Iterable[Tensor] | Iterable[dict],
        *,
        beta0: float | Tensor = 0.99,
        beta_star: float | Tensor = 1.0,
        delta: float | Tensor = 1000.0,
        max_trace_ratio: float = 1.0,
        differentiable: bool = False,
        mode: str = "local",
        least_squares: bool = True,
    ) -> None:
        self._graph: dict[Tensor, RLSState] = {}
        defaults = {
            "beta0": beta0,
            "beta_star": beta_star,
            "delta": delta,
            "max_trace_ratio": max_trace_ratio,
            "differentiable": bool(differentiable),
            "mode": mode,
            "least_squares": bool(least_squares),
        }
        super().__init__(params, defaults)

    def add_param_group(self, param_group: dict) -> None:
        """Adds the (only) param group; ValueError if the optimizer would hold two parameters."""
        held = sum(len(group["params"]) for group in self.param_groups)
        super().add_param_group(param_group)
        group = self.param_groups[-1]
        if held + len(group["params"]) != 1:
            self.param_groups.pop()
            raise ValueError(
                "RLSDFFOptimizer fits exactly one parameter (regressors, targets and "
                "weights belong to one layer); use one optimizer per layer"
            )
        try:
            _check_group(group)
        except ValueError:
            self.param_groups.pop()
            raise

    @property
    def parameter(self) -> Tensor:
        """The fitted parameter, as given."""
        return self.param_groups[0]["params"][0]

    def _shape(self) -> tuple[int, int, int]:
        """``(l, p, D)`` of the parameter (``l = 1`` for a ``(p, D)`` one)."""
        param = self.parameter
        return tuple(param.shape) if param.dim() == 3 else (1, *param.shape)

    def _global(self) -> bool:
        return self.param_groups[0]["mode"] == "global"

    def _fit_shape(self) -> tuple[int, int, int]:
        """``(rules, p, features)`` of the recursion: ``(l, p, D)``, or ``(1, p, l D)`` global."""
        n_rules, n_outputs, n_features = self._shape()
        return (1, n_outputs, n_rules * n_features) if self._global() else self._shape()

    def _to_fit_layout(self, h: Tensor) -> Tensor:
        """``(l, p, D)`` to the recursion's layout (inverse of :func:`split_global`)."""
        if not self._global():
            return h
        n_rules, n_outputs, n_features = self._shape()
        return h.transpose(0, 1).reshape(1, n_outputs, n_rules * n_features)

    def _to_rule_layout(self, h: Tensor) -> Tensor:
        return split_global(h, self._shape()[0]) if self._global() else h

    def _hyperparameters(self) -> tuple[Tensor, Tensor, Tensor, float]:
        group, param = self.param_groups[0], self.parameter
        beta0, beta_star, delta = (
            torch.as_tensor(group[k], dtype=param.dtype, device=param.device)
            for k in ("beta0", "beta_star", "delta")
        )
        return beta0, beta_star, delta, float(group["max_trace_ratio"])

    def _prior_covariance(self, delta: Tensor) -> Tensor:
        n_rules, _, n_features = self._fit_shape()
        param = self.parameter
        eye = torch.eye(n_features, dtype=param.dtype, device=param.device)
        return delta * eye.expand(n_rules, -1, -1)

    def rls_state(self) -> RLSState:
        """The current estimate ``H (l, p, D)`` and covariances ``P``.

        ``P`` is ``(l, D, D)`` in local mode and ``(1, l D, l D)`` in global mode. After
        differentiable steps both carry the autograd graph of the recursion; otherwise ``H`` is
        the parameter (viewed as ``(l, p, D)``) and ``P`` the stored covariances (the prior
        ``delta I`` before the first step).
        """
        param = self.parameter
        if param in self._graph:
            h, p = self._graph[param]
            return RLSState(self._to_rule_layout(h), p)
        stored = self.state[param].get("P")
        prior = stored if stored is not None else self._prior_covariance(self._hyperparameters()[2])
        return RLSState(param.view(self._shape()), prior)

    def _check_batch(
        self, regressors: Tensor, targets: Tensor, weights: Tensor | None
    ) -> tuple[Tensor, Tensor, Tensor]:
        n_rules, n_outputs, n_features = self._shape()
        dtype = self.parameter.dtype
        if not isinstance(regressors, Tensor) or regressors.dim() not in (1, 2):
            raise ValueError(
                f"regressors must be a tensor of shape (N, {n_features}) or ({n_features},)"
            )
        single = regressors.dim() == 1
        if single:
            regressors = regressors.unsqueeze(0)
            targets = targets.unsqueeze(0) if isinstance(targets, Tensor) else targets
            weights = weights.unsqueeze(0) if isinstance(weights, Tensor) else weights
        n = regressors.shape[0]
        if weights is None:
            weights = torch.ones(n, n_rules, dtype=dtype, device=regressors.device)
        check_tensor("regressors", regressors, (n, n_features), dtype)
        check_tensor("targets", targets, (n, n_outputs), dtype)
        check_tensor("weights", weights, (n, n_rules), dtype)
        if not bool(((weights >= 0) & (weights <= 1)).all()):
            raise ValueError("weights must lie in [0, 1] (normalised firing strengths)")
        return regressors, targets, weights

    def step(
        self,
        regressors: Tensor | None = None,
        targets: Tensor | None = None,
        weights: Tensor | None = None,
        closure: Callable[[], _Batch] | None = None,
    ) -> None:
        """Runs eq 12-14 over samples in order, updating the parameter and ``P`` in place.

        Args:
            regressors: ``Z_i``, shape ``(N, D)``, or ``(D,)`` for one sample.
            targets: ``y_i``, shape ``(N, p)`` or ``(p,)``.
            weights: normalised firing strengths in ``[0, 1]``, shape ``(N, l)`` or ``(l,)``
                (:func:`~torch_it2pf.membership.normalized_firing`); None: all 1 (plain RLS-DFF
                of eq 12-14 for every rule).
            closure: instead of the three tensors, a callable returning ``(regressors,
                targets)`` or ``(regressors, targets, weights)``.

        Raises:
            ValueError: on missing or doubly given data, wrong shapes or dtypes (those of the
                parameter), NaN/inf, or weights outside ``[0, 1]``.
        """
        if closure is not None:
            if regressors is not None or targets is not None or weights is not None:
                raise ValueError("give either regressors/targets/weights or a closure, not both")
            batch = closure()
            if not isinstance(batch, tuple) or len(batch) not in (2, 3):
                raise ValueError(
                    "the closure must return (regressors, targets) or "
                    "(regressors, targets, weights)"
                )
            regressors, targets = batch[0], batch[1]
            weights = batch[2] if len(batch) == 3 else None
        if regressors is None or targets is None:
            raise ValueError("step needs regressors and targets (or a closure returning them)")
        zs, ys, ws = self._check_batch(regressors, targets, weights)
        param = self.parameter
        differentiable = bool(self.param_groups[0]["differentiable"])
        with torch.set_grad_enabled(differentiable and torch.is_grad_enabled()):
            beta0, beta_star, delta, ratio = self._hyperparameters()
            h, p = self.rls_state()
            if differentiable and param not in self._graph:
                # a copy: a detached view shares the parameter's version counter, and the
                # in-place update below would invalidate the graph that starts from it
                h = h.detach().clone()
            if self._global():
                zs, ws = global_regressor(zs, ws), torch.ones_like(ws[:, :1])
            n_features = self._fit_shape()[2]
            inv_max_trace = 1.0 / (ratio * n_features * delta)
            h, p = rls_dff_fit_loop(
                self._to_fit_layout(h),
                p,
                zs,
                ys,
                ws,
                beta0,
                beta_star,
                inv_max_trace,
                bool(self.param_groups[0].get("least_squares", True)),
            )
        with torch.no_grad():
            param.copy_(self._to_rule_layout(h.detach()).view_as(param))
        state = self.state[param]
        state["P"] = p.detach()
        state["samples"] = int(state.get("samples", 0)) + zs.shape[0]
        if differentiable:
            self._graph[param] = RLSState(h, p)

    def load_state_dict(self, state_dict: dict) -> None:
        """Restores ``P``, the sample count and the hyperparameters (drops any autograd graph).

        Raises:
            ValueError: if the saved hyperparameters or ``P`` do not fit this parameter and mode.
        """
        previous = (self.param_groups[0].copy(), dict(self.state))
        super().load_state_dict(state_dict)
        self._graph.clear()
        n_rules, _, n_features = self._fit_shape()
        stored = self.state[self.parameter].get("P")
        try:
            _check_group(self.param_groups[0])
            if stored is not None:
                check_tensor(
                    "state P", stored, (n_rules, n_features, n_features), self.parameter.dtype
                )
        except ValueError:
            self.param_groups[0].update(previous[0])
            self.state.clear()
            self.state.update(previous[1])
            raise
