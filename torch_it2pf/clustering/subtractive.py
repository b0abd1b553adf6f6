"""Subtractive clustering (Chiu 1994) with MATLAB ``subclust`` conventions: picks the rule count l.

The data are scaled to the unit hypercube (by their own min/max, or by given bounds). Each point's
potential is ``P_i = sum_k exp(-alpha ||u_i - u_k||^2)`` with ``alpha = 4 / ra^2``. The point of
highest potential becomes a centre and every potential is revised,
``P_i <- P_i - P* exp(-beta ||u_i - u*||^2)`` with ``beta = 4 / rb^2`` and ``rb = squash * ra``.
A candidate whose potential ratio to the first centre's exceeds ``accept`` is taken; below
``reject`` the search stops; in between (the grey zone) it is taken if
``ratio + d_min / ra >= 1``, ``d_min`` being its distance to the nearest centre, and otherwise its
potential is zeroed and the next candidate is examined. Distances are divided by ``ra`` per
dimension when ``radius`` is a vector, as ``subclust`` does.
"""

from collections.abc import Sequence

import torch
from torch import Tensor

from ._checks import check_samples, column_label

__all__ = ["cluster_potentials", "subtractive_clustering"]

_CHUNK_ELEMENTS = 1 << 22


def _radius_vector(radius: float | Sequence[float] | Tensor, x: Tensor) -> Tensor:
    ra = torch.as_tensor(radius, dtype=x.dtype, device=x.device).flatten()
    if ra.numel() == 1:
        ra = ra.expand(x.shape[1])
    if ra.numel() != x.shape[1]:
        raise ValueError(f"radius must be a scalar or have {x.shape[1]} entries, got {ra.numel()}")
    if not bool(torch.isfinite(ra).all()) or not bool((ra > 0).all()):
        raise ValueError(f"radius must be positive and finite, got {ra.tolist()}")
    return ra


def _unit_scale(x: Tensor, bounds: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
    """Return ``(u, low, span)`` with ``u = (x - low) / span``."""
    if bounds is None:
        low, high = x.amin(dim=0), x.amax(dim=0)
    else:
        bounds = torch.as_tensor(bounds, dtype=x.dtype, device=x.device)
        if bounds.shape != (2, x.shape[1]):
            raise ValueError(f"bounds must have shape (2, {x.shape[1]}), got {tuple(bounds.shape)}")
        if not bool(torch.isfinite(bounds).all()):
            raise ValueError("bounds contains NaN or inf")
        low, high = bounds[0], bounds[1]
    span = high - low
    flat = torch.nonzero(span <= 0).flatten().tolist()
    if flat:
        labels = ", ".join(column_label(j, None) for j in flat)
        raise ValueError(f"x has zero range in {labels}: pass bounds or drop the column(s)")
    return (x - low) / span, low, span


def _potentials(u: Tensor, ra: Tensor) -> Tensor:
    """Mountain potentials of the rows of ``u`` (unit-scaled), ``O(N^2 n)`` in row chunks."""
    scaled = u * (2.0 / ra)  # ||(u_i - u_k) / ra||^2 * 4 = ||scaled_i - scaled_k||^2
    n_rows = scaled.shape[0]
    chunk = max(1, _CHUNK_ELEMENTS // max(1, n_rows * scaled.shape[1]))
    parts = []
    for start in range(0, n_rows, chunk):
        diff = scaled[start : start + chunk, None, :] - scaled[None, :, :]
        parts.append(torch.exp(-diff.square().sum(-1)).sum(-1))
    return torch.cat(parts)


def cluster_potentials(
    x: Tensor, radius: float | Sequence[float] | Tensor = 0.5, bounds: Tensor | None = None
) -> Tensor:
    """Initial subtractive-clustering potential of every sample.

    Args:
        x: samples, shape ``(N, n)``.
        radius: influence radius ``ra`` in unit-hypercube units, scalar or shape ``(n,)``.
        bounds: optional ``(2, n)`` tensor ``[min; max]`` used instead of the data's range.

    Returns:
        Potentials, shape ``(N,)``: ``P_i = sum_k exp(-4 ||(u_i - u_k) / ra||^2)``.
    """
    check_samples("x", x)
    ra = _radius_vector(radius, x)
    u, _, _ = _unit_scale(x, bounds)
    return _potentials(u, ra)


def subtractive_clustering(
    x: Tensor,
    radius: float | Sequence[float] | Tensor = 0.5,
    squash: float = 1.25,
    accept: float = 0.5,
    reject: float = 0.15,
    bounds: Tensor | None = None,
) -> Tensor:
    """Find cluster centres (and so the number of rules l) by subtractive clustering.

    Args:
        x: samples, shape ``(N, n)``.
        radius: influence radius ``ra`` in unit-hypercube units, scalar or shape ``(n,)``.
        squash: ``rb / ra``, the revision radius factor.
        accept: potential ratio above which a candidate is always accepted.
        reject: potential ratio below which the search stops.
        bounds: optional ``(2, n)`` tensor ``[min; max]`` used instead of the data's range.

    Returns:
        Centres in the units of ``x``, shape ``(l, n)``, in order of selection (the first is the
        sample of highest initial potential). ``l = centres.shape[0] >= 1``.

    Raises:
        ValueError: on a wrong shape, NaN/inf, a zero-range column without bounds, or parameters
            outside ``radius > 0``, ``squash > 0``, ``0 <= reject <= accept <= 1``.
    """
    check_samples("x", x)
    ra = _radius_vector(radius, x)
    if not squash > 0:
        raise ValueError(f"squash must be positive, got {squash}")
    if not 0.0 <= reject <= accept <= 1.0:
        raise ValueError(f"need 0 <= reject <= accept <= 1, got reject={reject}, accept={accept}")
    u, low, span = _unit_scale(x, bounds)
    potential = _potentials(u, ra)
    revise_scale = 2.0 / (squash * ra)  # beta ||.||^2 = ||(u_i - u*) * 2 / rb||^2
    first = float(potential.max())
    centres: list[Tensor] = []
    while True:
        k = int(torch.argmax(potential))
        peak = float(potential[k])
        ratio = peak / first
        if peak <= 0.0 or ratio <= reject:
            break
        if centres and ratio <= accept:
            d_min = torch.cdist((u[k] / ra)[None], torch.stack(centres) / ra).min()
            if ratio + float(d_min) < 1.0:
                potential[k] = 0.0
                continue
        centres.append(u[k])
        revision = torch.exp(-((u - u[k]) * revise_scale).square().sum(-1))
        potential = (potential - peak * revision).clamp_min(0.0)
    return torch.stack(centres) * span + low
