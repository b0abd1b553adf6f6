"""Public functional entry point for centre-of-sets type reduction (paper eq 21-23)."""

import torch
from torch import Tensor

from ._validation import check_rule_tensors, check_temperature
from .ekm import reduce_ekm
from .exact import reduce_exact
from .km import reduce_km
from .soft import reduce_soft

__all__ = [
    "TYPE_REDUCTION_METHODS",
    "crisp_output",
    "karnik_mendel",
    "type_reduce",
]

TYPE_REDUCTION_METHODS = ("km", "ekm", "exact", "soft")


def _reduce_block(
    method: str, y: Tensor, w_lower: Tensor, w_upper: Tensor, temperature: Tensor | None
) -> tuple[Tensor, Tensor]:
    """Runs one reducer core on a block of samples."""
    if method == "exact":
        return reduce_exact(y, w_lower, w_upper)
    if method == "soft":
        if temperature is None:
            raise ValueError("method='soft' needs a temperature")
        return reduce_soft(y, w_lower, w_upper, temperature)
    if method == "km":
        return reduce_km(y, w_lower, w_upper)
    if method == "ekm":
        return reduce_ekm(y, w_lower, w_upper)
    raise ValueError(
        "unknown type-reduction method " + method + "; valid methods: km, ekm, exact, soft"
    )


def type_reduce(
    method: str,
    y: Tensor,
    w_lower: Tensor,
    w_upper: Tensor,
    temperature: Tensor | None,
    block_elements: int = 65536,
) -> tuple[Tensor, Tensor]:
    """Dispatches to a reducer core by name without validation (TorchScript-compatible).

    Large batches are flattened and processed in blocks of about ``block_elements`` rule entries,
    which keeps every intermediate small enough to stay in cache (about 2 times faster at
    ``N = 1e6`` than one pass over the whole batch, see ``benchmarks/type_reduction.py``); each
    sample is reduced independently, so blocking does not change the result.

    Args:
        method: one of :data:`TYPE_REDUCTION_METHODS`.
        y: ``(*batch, R)`` crisp rule outputs.
        w_lower: ``(*batch, R)`` lower firing strengths, broadcastable with ``y``.
        w_upper: ``(*batch, R)`` upper firing strengths, broadcastable with ``y``.
        temperature: positive temperature tensor broadcastable to ``(*batch,)``, required by
            ``"soft"`` only.
        block_elements: block size in rule entries (``rows * R``).

    Returns:
        ``(y_l, y_r)``, each of shape ``(*batch,)``.
    """
    y, w_lower, w_upper = torch.broadcast_tensors(y, w_lower, w_upper)
    n_rules = y.shape[-1]
    rows = max(1, block_elements // n_rules)
    if y.numel() <= rows * n_rules:
        return _reduce_block(method, y, w_lower, w_upper, temperature)
    batch_shape = y.shape[:-1]
    y = y.reshape(-1, n_rules)
    w_lower = w_lower.reshape(-1, n_rules)
    w_upper = w_upper.reshape(-1, n_rules)
    if temperature is not None and temperature.dim() > 0:
        temperature = temperature.expand(batch_shape).reshape(-1)
    lefts: list[Tensor] = []
    rights: list[Tensor] = []
    for start in range(0, y.shape[0], rows):
        block_temperature = temperature
        if temperature is not None and temperature.dim() > 0:
            block_temperature = temperature[start : start + rows]
        y_l, y_r = _reduce_block(
            method,
            y[start : start + rows],
            w_lower[start : start + rows],
            w_upper[start : start + rows],
            block_temperature,
        )
        lefts.append(y_l)
        rights.append(y_r)
    return torch.cat(lefts).reshape(batch_shape), torch.cat(rights).reshape(batch_shape)


def karnik_mendel(
    y: Tensor,
    w_lower: Tensor,
    w_upper: Tensor,
    *,
    method: str = "exact",
    temperature: float | Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Centre-of-sets type reduction with crisp rule outputs (eq 21-22).

    Finds ``y_l = min`` and ``y_r = max`` of ``sum_j w_j y_j / sum_j w_j`` over the firing box
    ``w_lower <= w <= w_upper``. Switch points whose denominator is zero are excluded, so all-zero
    lower weights give a finite answer; when nothing fires (every upper weight of a sample is 0)
    both endpoints are the unweighted mean of that sample's rule outputs.

    Methods: ``"km"`` (iterative Karnik-Mendel), ``"ekm"`` (enhanced KM, Wu & Mendel 2009),
    ``"exact"`` (sort once, prefix/suffix sums give every switch point's candidate, min/max; no
    data-dependent loop) and ``"soft"`` (Boltzmann average over the same candidates at
    ``temperature``; each endpoint is within ``temperature * log(R + 1)`` of the exact one, on the
    inner side, see :mod:`.soft`). The first three agree to rounding. Unlike eq 21-22 as printed
    (``xi = 1..l-1``), the switch points run over ``0..R``: the ends are needed when lower weights
    vanish (e.g. only the last rule fires).

    Args:
        y: ``(*batch, R)`` crisp rule outputs ``y^j``.
        w_lower: lower firing strengths (LMF), broadcastable with ``y``, ``>= 0``.
        w_upper: upper firing strengths (UMF), broadcastable with ``y``, ``>= w_lower``.
        method: one of :data:`TYPE_REDUCTION_METHODS`.
        temperature: ``"soft"`` only: a positive float, or a positive tensor broadcastable to
            ``(*batch,)`` (gradients flow into it), in the units of ``y``.

    Returns:
        ``(y_l, y_r)``, each of shape ``(*batch,)`` where ``*batch`` is the broadcast batch shape.

    Raises:
        ValueError: on an unknown method (listing the valid ones), a bad temperature, NaN/inf,
            negative weights, ``w_lower > w_upper``, mismatched dtypes or non-broadcastable shapes.
    """
    if method not in TYPE_REDUCTION_METHODS:
        raise ValueError(
            f"unknown type-reduction method {method!r}; valid methods: "
            f"{', '.join(TYPE_REDUCTION_METHODS)}"
        )
    batch_shape = check_rule_tensors(y, w_lower, w_upper)
    temperature_tensor = check_temperature(temperature, method, y, batch_shape)
    return type_reduce(method, y, w_lower, w_upper, temperature_tensor)


def crisp_output(y_l: Tensor, y_r: Tensor) -> Tensor:
    """Crisp output of the IT2 system, the midpoint of the type-reduced interval (eq 23).

    Args:
        y_l: ``(*batch,)`` left endpoints.
        y_r: ``(*batch,)`` right endpoints (broadcastable with ``y_l``).

    Returns:
        ``(*batch,)`` crisp outputs ``(y_l + y_r) / 2``.
    """
    return 0.5 * (y_l + y_r)
