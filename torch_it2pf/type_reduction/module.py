"""``nn.Module`` wrapper around the type reducers, with a gradient-tunable soft temperature."""

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from torch_it2pf.constraints import inverse_softplus

from ._validation import check_rule_tensors, check_temperature
from .functional import TYPE_REDUCTION_METHODS, crisp_output, type_reduce

__all__ = ["TypeReducer"]


@torch.jit.unused
def _validate(
    method: str, y: Tensor, w_lower: Tensor, w_upper: Tensor, temperature: Tensor | None
) -> None:
    """Eager-mode input checks (the scripted module skips them)."""
    batch_shape = check_rule_tensors(y, w_lower, w_upper)
    check_temperature(temperature, method, y, batch_shape)


class TypeReducer(nn.Module):
    """Centre-of-sets type reduction and crisp output of an IT2 system (eq 21-23).

    For ``method="soft"`` the temperature is stored as ``raw_temperature`` and used as
    ``softplus(raw_temperature)``, so it stays positive while gradient descent tunes it. The module
    compiles with ``torch.jit.script`` for every method; the scripted module skips the input checks.

    Args:
        method: one of :data:`TYPE_REDUCTION_METHODS` (default ``"exact"``).
        temperature: initial temperature (``"soft"`` only, required there), in the units of ``y``.

    Raises:
        ValueError: on an unknown method, a missing or non-positive temperature for ``"soft"``, or
            a temperature given to another method.
    """

    method: str

    def __init__(self, method: str = "exact", temperature: float | None = None) -> None:
        super().__init__()
        if method not in TYPE_REDUCTION_METHODS:
            raise ValueError(
                f"unknown type-reduction method {method!r}; valid methods: "
                f"{', '.join(TYPE_REDUCTION_METHODS)}"
            )
        check_temperature(temperature, method, torch.empty(()), torch.Size())
        self.method = method
        if temperature is None:
            self.register_parameter("raw_temperature", None)
        else:
            raw = inverse_softplus(float(temperature))
            self.raw_temperature = nn.Parameter(raw.to(torch.get_default_dtype()))

    @property
    def temperature(self) -> Tensor | None:
        """Current positive temperature ``softplus(raw_temperature)``, or None."""
        return None if self.raw_temperature is None else F.softplus(self.raw_temperature)

    def forward(self, y: Tensor, w_lower: Tensor, w_upper: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Reduces the firing intervals and returns the crisp output and the interval.

        Args:
            y: ``(*batch, R)`` crisp rule outputs.
            w_lower: ``(*batch, R)`` lower firing strengths, broadcastable with ``y``.
            w_upper: ``(*batch, R)`` upper firing strengths, broadcastable with ``y``.

        Returns:
            ``(y_crisp, y_l, y_r)``, each ``(*batch,)``, with ``y_crisp = (y_l + y_r) / 2``.
        """
        temperature: Tensor | None = None
        raw = self.raw_temperature
        if raw is not None:
            temperature = F.softplus(raw).to(y.dtype)
        if not torch.jit.is_scripting():
            _validate(self.method, y, w_lower, w_upper, temperature)
        y_l, y_r = type_reduce(self.method, y, w_lower, w_upper, temperature)
        return crisp_output(y_l, y_r), y_l, y_r

    def extra_repr(self) -> str:
        temperature = self.temperature
        if temperature is None:
            return f"method={self.method!r}"
        return f"method={self.method!r}, temperature={float(temperature):.4g}"
