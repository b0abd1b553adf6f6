"""Input checks of the exported predictors, written so that TorchScript compiles them.

A scripted module cannot run the project's eager validators, and a wrong shape would otherwise
broadcast silently (a ``(B, 1, n)`` input against ``(n,)`` statistics, a state for another batch
size). These checks raise ``ValueError`` with a message naming the argument, the expected and the
actual shape or dtype; inside a scripted or loaded module TorchScript re-raises them as
``torch.jit.Error`` whose last line reads ``builtins.ValueError: <message>``.
"""

import torch
from torch import Tensor

__all__ = ["check_finite", "check_sample", "check_sequence", "check_state", "dtype_name"]


def dtype_name(dtype: torch.dtype) -> str:
    """Readable name of a dtype (TorchScript prints dtypes as integers)."""
    names = [
        (torch.float64, "float64"),
        (torch.float32, "float32"),
        (torch.float16, "float16"),
        (torch.bfloat16, "bfloat16"),
        (torch.int64, "int64"),
        (torch.int32, "int32"),
        (torch.int16, "int16"),
        (torch.int8, "int8"),
        (torch.uint8, "uint8"),
        (torch.bool, "bool"),
        (torch.complex64, "complex64"),
        (torch.complex128, "complex128"),
    ]
    for candidate, name in names:
        if dtype == candidate:
            return name
    return "an unsupported dtype"


def check_finite(name: str, x: Tensor) -> None:
    """Raises if ``x`` (not empty) holds NaN or inf: ``max |x|`` is NaN or inf exactly then (two
    tensor operations; ``isfinite(x).all()`` takes five in TorchScript, ``(x - x) == 0`` three)."""
    if not float(x.abs().max()) < float("inf"):
        raise ValueError(f"{name} contains NaN or inf")


def _check_dtype(name: str, x: Tensor, dtype: torch.dtype) -> None:
    if x.dtype != dtype:
        raise ValueError(
            f"{name} must have dtype {dtype_name(dtype)} (the model's), got "
            f"{dtype_name(x.dtype)}; convert it with .to(torch.{dtype_name(dtype)})"
        )


def check_sequence(x: Tensor, n_inputs: int, dtype: torch.dtype) -> None:
    """Requires a finite batch of sequences ``(B, T, n)`` with ``B, T >= 1`` and the model's n.

    Args:
        x: the input of ``forward``.
        n_inputs: the model's input width ``n``.
        dtype: the model's dtype.
    """
    if x.dim() != 3:
        raise ValueError(
            f"x must be 3-D (B, T, n) with n = {n_inputs}, got shape "
            f"{list(x.shape)}; for one sequence use x.unsqueeze(0)"
        )
    if x.size(-1) != n_inputs:
        raise ValueError(
            f"x has {x.size(-1)} features in its last dimension but the model "
            f"takes n = {n_inputs}; got shape {list(x.shape)}"
        )
    if x.size(0) == 0 or x.size(1) == 0:
        raise ValueError(
            f"x must have B >= 1 sequences of T >= 1 samples, got shape {list(x.shape)}"
        )
    _check_dtype("x", x, dtype)
    check_finite("x", x)


def check_sample(x_t: Tensor, n_inputs: int, dtype: torch.dtype) -> None:
    """Requires a finite batch of samples ``(B, n)`` with ``B >= 1`` and the model's n."""
    if x_t.dim() != 2:
        raise ValueError(
            f"x_t must be 2-D (B, n) with n = {n_inputs}, got shape "
            f"{list(x_t.shape)}; for one stream use x_t.unsqueeze(0)"
        )
    if x_t.size(1) != n_inputs:
        raise ValueError(
            f"x_t has {x_t.size(1)} features but the model takes n = {n_inputs}; "
            f"got shape {list(x_t.shape)}"
        )
    if x_t.size(0) == 0:
        raise ValueError("x_t must hold at least one stream, got shape " + str(list(x_t.shape)))
    _check_dtype("x_t", x_t, dtype)
    check_finite("x_t", x_t)


def check_state(state: list[Tensor], expected: list[list[int]], names: list[str]) -> None:
    """Requires every state tensor to have its expected shape (its batch equal to ``x_t``'s).

    Args:
        state: the state tensors passed to ``step``.
        expected: their shapes for the batch of ``x_t`` (from ``init_state``'s layout).
        names: their names, for the message.
    """
    for i in range(len(expected)):
        shape = expected[i]
        if list(state[i].shape) != shape:
            raise ValueError(
                f"state {names[i]} has shape {list(state[i].shape)} but x_t needs "
                f"{shape} (batch {shape[0]}); call init_state({shape[0]})"
            )
