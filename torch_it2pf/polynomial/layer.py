"""Polynomial-operator consequent layer: rule outputs ``y^j = H^j Z_i`` (eq 11) and their type
reduction (eq 21-23), with the consequents ``H`` as an ``nn.Parameter``.

The layer is linear in its parameters: :meth:`PolynomialOperatorLayer.regressor` gives ``Z_i``,
so the consequents can be fitted by membership-weighted recursive least squares
(:class:`~torch_it2pf.optim.RLSDFFOptimizer`, eq 12-14) as well as trained by gradient through
any of the type reducers (``soft`` is smooth everywhere; ``exact``, ``km`` and ``ekm`` are
piecewise smooth).
"""

from typing import NamedTuple

import torch
from torch import Tensor, nn

from torch_it2pf.type_reduction import TypeReducer

from ._validation import POLYNOMIAL_TERMS, check_degree, check_terms, check_vectors
from .regressor import polynomial_regressor_core

__all__ = ["CONSEQUENT_REGRESSORS", "LayerOutput", "PolynomialOperatorLayer"]

#: ``polynomial``: ``Z_i`` of eq 11; ``linear``: the first-order TSK regressor ``[z, 1]``
#: (the linear ablation of Table I, :func:`~torch_it2pf.polynomial.linear_regressor`).
CONSEQUENT_REGRESSORS = ("polynomial", "linear")


class LayerOutput(NamedTuple):
    """What :meth:`PolynomialOperatorLayer.forward` returns.

    Attributes:
        y: ``(*batch, p)`` crisp output ``(y_l + y_r) / 2`` (eq 23).
        y_lower: ``(*batch, p)`` left end of the type-reduced interval (eq 21).
        y_upper: ``(*batch, p)`` right end (eq 22).
        rule_outputs: ``(*batch, p, l)`` consequent of every rule, ``y^j = H^j Z_i`` (eq 11).
    """

    y: Tensor
    y_lower: Tensor
    y_upper: Tensor
    rule_outputs: Tensor


@torch.jit.unused
def _check_kinematics(
    z: Tensor,
    v: Tensor | None,
    a: Tensor | None,
    terms: list[str],
    n_inputs: int,
    dtype: torch.dtype,
) -> None:
    """Eager-mode checks of the regressor inputs (the scripted module skips them); ``terms``
    lists the blocks whose inputs are needed (none for the linear regressor)."""
    for term, name, tensor in (("zv", "v", v), ("za", "a", a)):
        if term in terms and tensor is None:
            raise ValueError(f"terms include {term!r} but {name} is None")
    check_vectors({"z": z, "v": v if "zv" in terms else None, "a": a if "za" in terms else None})
    if z.shape[-1] != n_inputs:
        raise ValueError(f"z must have shape (*batch, {n_inputs}), got {tuple(z.shape)}")
    if z.dtype != dtype:
        raise ValueError(f"z has dtype {z.dtype} but the consequents have {dtype}")


@torch.jit.unused
def _check_rules(
    regressors: Tensor, consequents: Tensor | None, shape: torch.Size, dtype: torch.dtype
) -> None:
    """Eager-mode checks of the regressors and substitute consequents."""
    if (
        not isinstance(regressors, Tensor)
        or regressors.dim() < 1
        or regressors.shape[-1] != shape[-1]
        or regressors.dtype != dtype
    ):
        raise ValueError(f"regressors must be a {dtype} tensor of shape (*batch, {shape[-1]})")
    if consequents is not None and (
        not isinstance(consequents, Tensor)
        or consequents.shape != shape
        or consequents.dtype != dtype
    ):
        raise ValueError(f"consequents must be a {dtype} tensor of shape {tuple(shape)}")


@torch.jit.unused
def _check_firing(lower: Tensor, upper: Tensor, batch: tuple[int, ...], n_rules: int) -> None:
    """Eager-mode shape checks of the firing interval (the reducer checks the values)."""
    expected = tuple(batch) + (n_rules,)
    for name, bound in (("lower", lower), ("upper", upper)):
        if not isinstance(bound, Tensor) or tuple(bound.shape) != expected:
            raise ValueError(
                f"{name} must have shape (*batch, l) = {expected}, got "
                f"{tuple(getattr(bound, 'shape', ()))}"
            )


class PolynomialOperatorLayer(nn.Module):
    """Rule consequents on the polynomial regressor, and their type reduction (eq 11, 21-23).

    Rule ``j`` maps the regressor ``Z_i = [<z, a>, <z, v>, <z, z>] (D,)`` (eq 8-11, optional bias
    column) to ``y^j = H^j Z_i (p,)``; the firing interval ``[lower_j, upper_j]`` of every rule
    (any :class:`~torch_it2pf.membership.MembershipLayer`) weights them in the centre-of-sets
    type reduction, done separately for each output. Compiles with ``torch.jit.script`` (the
    scripted module skips the input checks).

    Args:
        n_inputs: ``n``, the size of ``z``, ``v`` and ``a``.
        n_outputs: ``p``.
        n_rules: ``l``.
        degree: ``d >= 1`` of the polynomial operator (eq 9).
        bias: append a constant-1 column to ``Z_i`` (not in the paper).
        terms: which regressor blocks, in which order; default the paper's ``("za", "zv", "zz")``.
        regressor: ``"polynomial"`` (eq 11, ``D = len(terms) n^2 [+ 1]``) or ``"linear"``
            (``[z, 1]``, ``D = n [+ 1]``; ``v``, ``a`` and ``terms`` are not used).
        reducer: type-reduction method (``exact``, ``km``, ``ekm`` or ``soft``).
        temperature: ``soft`` only (required there): initial temperature, in output units.
        dtype: dtype of the consequents.

    Attributes:
        consequents: ``nn.Parameter`` ``H`` of shape ``(l, p, D)``, initially 0.
        type_reducer: the :class:`~torch_it2pf.type_reduction.TypeReducer`.

    Raises:
        ValueError: on sizes below 1, a bad degree or terms, an unknown regressor or reducer, or a
            missing or misplaced temperature.
    """

    n_inputs: int
    n_outputs: int
    n_rules: int
    n_features: int
    degree: int
    bias: bool
    terms: list[str]
    linear: bool

    def __init__(
        self,
        n_inputs: int,
        n_outputs: int,
        n_rules: int,
        *,
        degree: int = 2,
        bias: bool = True,
        terms: tuple[str, ...] = POLYNOMIAL_TERMS,
        regressor: str = "polynomial",
        reducer: str = "exact",
        temperature: float | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        super().__init__()
        sizes = {"n_inputs": n_inputs, "n_outputs": n_outputs, "n_rules": n_rules}
        for name, size in sizes.items():
            if isinstance(size, bool) or not isinstance(size, int) or size < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {size!r}")
        self.n_inputs, self.n_outputs, self.n_rules = n_inputs, n_outputs, n_rules
        self.degree = check_degree(degree)
        self.bias = bool(bias)
        self.terms = check_terms(terms)
        if regressor not in CONSEQUENT_REGRESSORS:
            raise ValueError(
                f"unknown regressor {regressor!r}; valid regressors: "
                f"{', '.join(CONSEQUENT_REGRESSORS)}"
            )
        self.linear = regressor == "linear"
        width = n_inputs if self.linear else len(self.terms) * n_inputs * n_inputs
        self.n_features = width + int(self.bias)
        self.consequents = nn.Parameter(
            torch.zeros(n_rules, n_outputs, self.n_features, dtype=dtype)
        )
        self.type_reducer = TypeReducer(reducer, temperature).to(dtype)

    def regressor(self, z: Tensor, v: Tensor | None = None, a: Tensor | None = None) -> Tensor:
        """The regressor ``Z_i`` the layer is linear in (eq 11, or ``[z, 1]`` if linear).

        Args:
            z: ``(*batch, n)`` inputs (z-scores in GP-IT2PFL).
            v: ``(*batch, n)`` velocities (may be None when ``"zv"`` is not in ``terms``).
            a: ``(*batch, n)`` accelerations (may be None when ``"za"`` is not in ``terms``).

        Returns:
            ``(*batch, D)``.

        Raises:
            ValueError: (eager mode) on wrong shapes or dtypes, NaN/inf, or a missing ``v``/``a``.
        """
        if not torch.jit.is_scripting():
            needed = [] if self.linear else self.terms
            _check_kinematics(z, v, a, needed, self.n_inputs, self.consequents.dtype)
        if not self.linear:
            return polynomial_regressor_core(z, v, a, self.degree, self.bias, self.terms)
        if self.bias:
            return torch.cat([z, torch.ones_like(z[..., :1])], dim=-1)
        return z

    def rule_outputs(self, regressors: Tensor, consequents: Tensor | None = None) -> Tensor:
        """``y^j = H^j Z_i`` for every rule (eq 11).

        Args:
            regressors: ``(*batch, D)``.
            consequents: ``(l, p, D)`` to use instead of the parameter (e.g. the
                graph-carrying estimate of a differentiable RLS-DFF fit).

        Returns:
            ``(*batch, p, l)``.

        Raises:
            ValueError: (eager mode) on a wrong shape or dtype of either argument.
        """
        if not torch.jit.is_scripting():
            _check_rules(regressors, consequents, self.consequents.shape, self.consequents.dtype)
        h = self.consequents if consequents is None else consequents
        n_rules, n_outputs, n_features = h.shape
        # one (*batch, D) x (D, p l) product: faster than the equivalent einsum at small batches
        flat = regressors @ h.permute(2, 1, 0).reshape(n_features, n_outputs * n_rules)
        shape = list(regressors.shape[:-1])
        shape.extend([n_outputs, n_rules])
        return flat.reshape(shape)

    def reduce(self, rule_outputs: Tensor, lower: Tensor, upper: Tensor) -> LayerOutput:
        """Type-reduces rule outputs per output (eq 21-23).

        Args:
            rule_outputs: ``(*batch, p, l)``.
            lower: ``(*batch, l)`` lower firing strengths.
            upper: ``(*batch, l)`` upper firing strengths, ``>= lower``.

        Returns:
            :class:`LayerOutput`.

        Raises:
            ValueError: (eager mode) on shapes that do not broadcast, NaN/inf, negative firing
                strengths or ``lower > upper``.
        """
        y, y_l, y_r = self.type_reducer(rule_outputs, lower.unsqueeze(-2), upper.unsqueeze(-2))
        return LayerOutput(y, y_l, y_r, rule_outputs)

    def forward(
        self,
        z: Tensor,
        v: Tensor | None,
        a: Tensor | None,
        lower: Tensor,
        upper: Tensor,
        consequents: Tensor | None = None,
    ) -> LayerOutput:
        """Rule outputs (eq 11) and the type-reduced output (eq 21-23).

        Args:
            z: ``(*batch, n)`` inputs.
            v: ``(*batch, n)`` velocities (may be None when ``"zv"`` is not in ``terms``).
            a: ``(*batch, n)`` accelerations (may be None when ``"za"`` is not in ``terms``).
            lower: ``(*batch, l)`` lower firing strengths (LMF, eq 19).
            upper: ``(*batch, l)`` upper firing strengths (UMF, eq 19).
            consequents: ``(l, p, D)`` to use instead of the parameter (default None).

        Returns:
            :class:`LayerOutput` ``(y, y_lower, y_upper, rule_outputs)``.

        Raises:
            ValueError: (eager mode) on wrong shapes or dtypes, NaN/inf, a missing ``v`` or
                ``a``, negative firing strengths or ``lower > upper``.
        """
        regressors = self.regressor(z, v, a)
        if not torch.jit.is_scripting():
            _check_firing(lower, upper, tuple(z.shape[:-1]), self.n_rules)
        return self.reduce(self.rule_outputs(regressors, consequents), lower, upper)

    def extra_repr(self) -> str:
        sizes = f"n_inputs={self.n_inputs}, n_outputs={self.n_outputs}, n_rules={self.n_rules}"
        if self.linear:
            return f"{sizes}, regressor='linear', bias={self.bias}"
        return f"{sizes}, degree={self.degree}, bias={self.bias}, terms={tuple(self.terms)}"
