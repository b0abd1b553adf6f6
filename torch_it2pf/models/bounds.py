"""Bounded extrapolation: soft saturation of the consequent inputs and of the output.

A rule consequent ``y^j = H^j Z_i`` (eq 11) is a polynomial of the position, velocity and
acceleration: fitted on one operator's data, it grows without bound on another's, which moves
differently (faster, elsewhere in the workspace). Two guards keep a fitted model within what its
data supports; both are the identity inside the training range and saturate smoothly outside it:

* the consequent inputs ``(z, v, a)`` saturate at the training range widened by a margin
  (``input_margin`` times its span), so no rule is evaluated far outside where it was fitted;
* the type-reduced interval ``[y_l, y_r]`` saturates at the training output range widened by
  ``output_margin`` times its span, so the prediction cannot leave the workspace the data spans
  by more than that fraction.

The saturation (:func:`soft_clamp`) is ``x`` on ``[lower, upper]`` and
``upper + m tanh((x - upper) / m)`` above (``lower - m tanh((lower - x) / m)`` below): continuous
with a continuous first derivative, monotone, and never beyond ``[lower - m, upper + m]``. The
membership grades (eq 6, 18-19) still see the unsaturated inputs: far from the data the GP
posterior widens, which is what the footprint of uncertainty reports.
"""

import torch
from torch import Tensor

__all__ = ["soft_clamp", "support_bounds"]


def soft_clamp(x: Tensor, lower: Tensor, upper: Tensor, margin: Tensor) -> Tensor:
    """Identity on ``[lower, upper]``, smooth saturation to ``[lower - margin, upper + margin]``.

    Args:
        x: ``(*batch, k)`` values.
        lower, upper: ``(k,)`` (or broadcastable) range with ``lower <= upper``.
        margin: ``(k,)`` positive saturation width.

    Returns:
        ``(*batch, k)``, monotone in ``x``, C1, and equal to ``x`` inside the range.
    """
    above = upper + margin * torch.tanh((x - upper) / margin)
    below = lower - margin * torch.tanh((lower - x) / margin)
    return torch.where(x > upper, above, torch.where(x < lower, below, x))


def support_bounds(values: Tensor, margin: float) -> tuple[Tensor, Tensor, Tensor]:
    """Per-column range of ``values (N, k)`` and its saturation margin ``margin * span``.

    The margin is floored at the dtype's ``sqrt(eps)`` (a column that never varies saturates at
    once instead of dividing by zero).

    Returns:
        ``(lower, upper, margin)``, each ``(k,)``.
    """
    lower, upper = values.amin(0), values.amax(0)
    floor = torch.finfo(values.dtype).eps ** 0.5
    return lower, upper, ((upper - lower) * margin).clamp_min(floor)
