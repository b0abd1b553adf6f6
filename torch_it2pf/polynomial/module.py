"""``nn.Module`` wrapper around the polynomial regressor ``Z_i`` (eq 11)."""

import torch
from torch import Tensor, nn

from ._validation import POLYNOMIAL_TERMS, check_degree, check_terms, check_vectors
from .regressor import polynomial_regressor_core

__all__ = ["PolynomialRegressor"]


@torch.jit.unused
def _validate(z: Tensor, v: Tensor | None, a: Tensor | None, terms: list[str]) -> None:
    """Eager-mode input checks (the scripted module skips them)."""
    for term, name, tensor in (("zv", "v", v), ("za", "a", a)):
        if term in terms and tensor is None:
            raise ValueError(f"terms include {term!r} but {name} is None")
    check_vectors({"z": z, "v": v if "zv" in terms else None, "a": a if "za" in terms else None})


class PolynomialRegressor(nn.Module):
    """Builds ``Z_i = [<z, a>, <z, v>, <z, z>]`` (eq 11), optionally with a bias column.

    Has no parameters; compiles with ``torch.jit.script`` (the scripted module skips the input
    checks).

    Args:
        degree: ``d >= 1`` of the polynomial operator (eq 9).
        bias: append a trailing constant-1 column.
        terms: which blocks, in which order; default the paper's ``("za", "zv", "zz")``.

    Raises:
        ValueError: on a bad degree or unknown/repeated/no terms.
    """

    degree: int
    bias: bool
    terms: list[str]

    def __init__(
        self, degree: int, bias: bool = False, terms: tuple[str, ...] = POLYNOMIAL_TERMS
    ) -> None:
        super().__init__()
        self.degree = check_degree(degree)
        self.bias = bool(bias)
        self.terms = check_terms(terms)

    def n_features(self, n: int) -> int:
        """Number of regressor columns for ``n`` input features: ``len(terms) n^2 [+ 1]``."""
        return len(self.terms) * n * n + int(self.bias)

    def forward(self, z: Tensor, v: Tensor | None = None, a: Tensor | None = None) -> Tensor:
        """Regressor for a batch of samples.

        Args:
            z: ``(*batch, n)`` z-scored inputs.
            v: ``(*batch, n)`` velocities (may be None when ``"zv"`` is not selected).
            a: ``(*batch, n)`` accelerations (may be None when ``"za"`` is not selected).

        Returns:
            ``(*batch, n_features(n))``.
        """
        if not torch.jit.is_scripting():
            _validate(z, v, a, self.terms)
        return polynomial_regressor_core(z, v, a, self.degree, self.bias, self.terms)

    def extra_repr(self) -> str:
        return f"degree={self.degree}, bias={self.bias}, terms={tuple(self.terms)}"
