"""Constrained hyperparameters: stored raw, mapped into their domain, as GPyTorch does.

Every positive hyperparameter of the toolkit (GP kernel variance, length scale and noise, the
confidence coefficient alpha, the FCM exponent's excess ``chi - 1``, beta*, the RLS prior scale,
the soft type-reducer temperature, Gaussian set widths) is ``softplus(raw)``; ``beta0`` in
``(0, 1]`` is ``sigmoid(raw)``. :func:`inverse_softplus` gives the raw value of a positive one,
so gradient tuning moves the raw value and the constrained one stays valid.
"""

import torch
from torch import Tensor

__all__ = ["inverse_softplus"]


def inverse_softplus(value: Tensor | float) -> Tensor:
    """``raw`` with ``softplus(raw) == value`` (elementwise), stable for small and large values.

    ``value + log(-expm1(-value))``; ``value = 0``, a closed end of the domain, maps to ``-inf``
    (whose gradient is 0: the value stays fixed). A float becomes a float64 0-d tensor.
    """
    value = torch.as_tensor(value, dtype=torch.float64) if not isinstance(value, Tensor) else value
    return value + torch.log(-torch.expm1(-value))
