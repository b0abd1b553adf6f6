"""z-score normalisation of the inputs, ``z = (x - mu_x) / sigma_x`` (paper eq 1 and 7)."""

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from torch_it2pf._validation import check_finite

from ._checks import check_samples, column_label

__all__ = ["ZScore"]


class ZScore(nn.Module):
    """Per-column z-score normaliser with its statistics stored as buffers.

    ``sigma_x`` is the sample standard deviation (Bessel-corrected, ``N - 1``), as MATLAB's
    ``zscore`` computes it. The buffers ``mean`` and ``std`` (shape ``(n,)``) round-trip through
    ``state_dict`` and are visible to TorchScript; ``transform`` and ``inverse_transform`` script.

    Args:
        n_features: number of columns ``n``. Give it to load a ``state_dict`` into a fresh module;
            leave it ``None`` to let :meth:`fit` size the buffers.
        dtype: dtype of the buffers before :meth:`fit` (``fit`` adopts the data's dtype).

    A zero ``std`` marks an unfitted module; a fitted one never has one, because :meth:`fit`
    rejects constant columns.
    """

    mean: Tensor
    std: Tensor

    def __init__(self, n_features: int | None = None, *, dtype: torch.dtype = torch.float64):
        super().__init__()
        if n_features is not None and n_features < 1:
            raise ValueError(f"n_features must be a positive integer, got {n_features}")
        size = 0 if n_features is None else int(n_features)
        self.register_buffer("mean", torch.zeros(size, dtype=dtype))
        self.register_buffer("std", torch.zeros(size, dtype=dtype))

    def fit(self, x: Tensor, names: Sequence[str] | None = None) -> "ZScore":
        """Estimate ``mu_x`` and ``sigma_x`` from samples.

        Args:
            x: samples, shape ``(N, n)`` with ``N >= 2``.
            names: optional column names, used only in error messages.

        Returns:
            ``self``.

        Raises:
            ValueError: on a wrong shape, NaN/inf, a width that disagrees with ``n_features``, or
                a constant column (its index and name are in the message).
        """
        check_samples("x", x, min_rows=2)
        n = x.shape[1]
        if names is not None and len(names) != n:
            raise ValueError(f"names has {len(names)} entries but x has {n} columns")
        if self.mean.numel() not in (0, n):
            raise ValueError(f"x has {n} columns but this ZScore was built for {self.mean.numel()}")
        mean = x.mean(dim=0)
        std = x.std(dim=0, correction=1)
        # Rounding leaves a few ulps of spread in a column of identical values.
        floor = 8.0 * torch.finfo(x.dtype).eps * x.abs().amax(dim=0)
        constant = torch.nonzero(std <= floor).flatten().tolist()
        if constant:
            labels = ", ".join(column_label(j, names) for j in constant)
            raise ValueError(
                f"x has constant {labels}: a z-score would divide by zero; drop the column(s)"
            )
        self.mean = mean.detach().clone()
        self.std = std.detach().clone()
        return self

    @torch.jit.export
    def transform(self, x: Tensor) -> Tensor:
        """Map inputs to z-scores.

        Args:
            x: inputs, shape ``(*batch, n)``.

        Returns:
            ``(x - mean) / std``, shape ``(*batch, n)``, in ``x``'s dtype.
        """
        if not torch.jit.is_scripting():
            self._check_input("x", x)
        return (x - self.mean.to(x.dtype)) / self.std.to(x.dtype)

    @torch.jit.export
    def inverse_transform(self, z: Tensor) -> Tensor:
        """Map z-scores back to input units: ``z * std + mean``, shape ``(*batch, n)``."""
        if not torch.jit.is_scripting():
            self._check_input("z", z)
        return z * self.std.to(z.dtype) + self.mean.to(z.dtype)

    def forward(self, x: Tensor) -> Tensor:
        """Same as :meth:`transform`."""
        return self.transform(x)

    @torch.jit.unused
    def _check_input(self, name: str, x: Tensor) -> None:
        if self.std.numel() == 0 or not bool((self.std > 0).all()):
            raise ValueError("ZScore is not fitted: call fit(x) first")
        check_finite(x, name)
        if x.dim() < 1 or x.shape[-1] != self.std.numel():
            raise ValueError(
                f"{name} must have shape (*batch, {self.std.numel()}), got {tuple(x.shape)}"
            )
