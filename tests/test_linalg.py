"""The shared linear algebra (``torch_it2pf.linalg``) against brute force."""

import math

import pytest
import torch

from torch_it2pf.linalg import cholesky_with_jitter, rbf_kernel, symmetrize

F64 = torch.float64


def _brute_force_kernel(a, b, lengthscale, outputscale):
    """``(l, M, K)`` by explicit loops over rules and pairs, ``lengthscale`` ``(l, d)``."""
    out = torch.empty(lengthscale.shape[0], a.shape[0], b.shape[0], dtype=F64)
    for r in range(lengthscale.shape[0]):
        for i in range(a.shape[0]):
            for j in range(b.shape[0]):
                d = (a[i] - b[j]) / lengthscale[r]
                out[r, i, j] = outputscale[r] * math.exp(-0.5 * float(d @ d))
    return out


@pytest.mark.parametrize("ard", [False, True])
def test_rbf_kernel_equals_brute_force(ard):
    gen = torch.Generator().manual_seed(0)
    a, b = torch.randn(5, 3, generator=gen, dtype=F64), torch.randn(4, 3, generator=gen, dtype=F64)
    lengthscale = 0.5 + torch.rand((2, 3) if ard else (2,), generator=gen, dtype=F64)
    outputscale = 0.5 + torch.rand(2, generator=gen, dtype=F64)
    full = lengthscale if ard else lengthscale.unsqueeze(-1).expand(2, 3)
    expected = _brute_force_kernel(a, b, full, outputscale)
    torch.testing.assert_close(
        rbf_kernel(a, b, lengthscale, outputscale), expected, atol=1e-14, rtol=0
    )
    # per-rule inputs (l, M, d) give the same as shared inputs
    batched = rbf_kernel(a.expand(2, 5, 3), b.expand(2, 4, 3), lengthscale, outputscale)
    torch.testing.assert_close(batched, expected, atol=1e-14, rtol=0)
    scripted = torch.jit.script(rbf_kernel)
    torch.testing.assert_close(
        scripted(a, b, lengthscale, outputscale), expected, atol=1e-14, rtol=0
    )


def test_cholesky_with_jitter_adds_jitter_only_where_needed():
    good = torch.tensor([[2.0, 0.5], [0.5, 1.0]], dtype=F64)
    singular = torch.tensor([[1.0, 1.0], [1.0, 1.0]], dtype=F64)
    factor = cholesky_with_jitter(torch.stack([good, singular]))
    torch.testing.assert_close(factor[0], torch.linalg.cholesky(good), rtol=0, atol=0)
    torch.testing.assert_close(factor[1] @ factor[1].T, singular, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="not positive definite.*check the inputs"):
        cholesky_with_jitter(-torch.eye(2, dtype=F64), "check the inputs")


def test_cholesky_with_jitter_reads_both_triangles():
    """A slightly asymmetric input is factored as its symmetric part."""
    a = torch.tensor([[4.0, 1.0 + 1e-9], [1.0 - 1e-9, 3.0]], dtype=F64)
    factor = cholesky_with_jitter(a)
    torch.testing.assert_close(factor @ factor.T, symmetrize(a), atol=1e-15, rtol=0)
