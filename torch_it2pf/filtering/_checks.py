"""Input validation shared by the filtering modules (Python only, never scripted)."""

from torch import Tensor

from torch_it2pf._validation import check_finite

__all__ = ["check_trailing"]


def check_trailing(name: str, x: Tensor, trailing: tuple[int, ...], pattern: str) -> None:
    """Raise ValueError unless ``x`` is finite and its trailing dimensions equal ``trailing``."""
    check_finite(x, name)
    if x.dim() < len(trailing) or tuple(x.shape[x.dim() - len(trailing) :]) != trailing:
        raise ValueError(f"{name} must have shape {pattern}, got {tuple(x.shape)}")
