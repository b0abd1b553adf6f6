"""Tests for the polynomial operator and regressors (paper eq 9-11)."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torch_it2pf.polynomial import (
    POLYNOMIAL_TERMS,
    PolynomialRegressor,
    linear_regressor,
    polynomial_operator,
    polynomial_operator_core,
    polynomial_regressor,
    polynomial_regressor_core,
)

F64 = torch.float64


def loop_operator(z, alpha, degree):
    """Plain-Python transcription of eq 9: col_p <z, alpha_p>, entry g of block p."""
    n = len(z)
    return [
        sum(z[g] ** (degree - q) * alpha[p] ** (q - 1) for q in range(1, degree + 1))
        for p in range(n)
        for g in range(n)
    ]


def sample(n, batch=7, seed=0, dtype=F64):
    generator = torch.Generator().manual_seed(seed)
    return [torch.randn(batch, n, generator=generator, dtype=F64).to(dtype) for _ in range(3)]


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_operator_matches_loop_transcription(n, degree):
    z, alpha, _ = sample(n, seed=10 * n + degree)
    out = polynomial_operator(z, alpha, degree)
    solo = polynomial_operator(z, z, degree)
    assert out.shape == (7, n * n)
    for i in range(z.shape[0]):
        zi, ai = z[i].tolist(), alpha[i].tolist()
        expected = torch.tensor(loop_operator(zi, ai, degree), dtype=F64)
        torch.testing.assert_close(out[i], expected, rtol=1e-13, atol=1e-13)
        torch.testing.assert_close(
            solo[i], torch.tensor(loop_operator(zi, zi, degree), dtype=F64), rtol=1e-13, atol=1e-13
        )


@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_solo_operator_closed_forms(degree):
    z, alpha, _ = sample(4, seed=degree)
    solo = polynomial_operator(z, z, degree).reshape(7, 4, 4)
    # eq 10: the p-th element of <z, z_p> is d * z_p^(d-1)
    torch.testing.assert_close(torch.diagonal(solo, dim1=-2, dim2=-1), degree * z ** (degree - 1))
    torch.testing.assert_close(solo, solo.transpose(-1, -2))  # symmetric in (p, g)
    # geometric sum: (z_g^d - alpha_p^d) / (z_g - alpha_p) off the diagonal z_g == alpha_p
    cross = polynomial_operator(z, alpha, degree).reshape(7, 4, 4)
    zg, ap = z.unsqueeze(-2), alpha.unsqueeze(-1)
    torch.testing.assert_close(cross, (zg**degree - ap**degree) / (zg - ap))


def test_regressor_layout_bias_and_terms():
    z, v, a = sample(3)
    full = polynomial_regressor(z, v, a, 2, bias=True)
    assert full.shape == (7, 3 * 9 + 1)
    torch.testing.assert_close(full[:, 0:9], polynomial_operator(z, a, 2), rtol=0, atol=0)
    torch.testing.assert_close(full[:, 9:18], polynomial_operator(z, v, 2), rtol=0, atol=0)
    torch.testing.assert_close(full[:, 18:27], polynomial_operator(z, z, 2), rtol=0, atol=0)
    assert bool((full[:, -1] == 1).all())
    solo = polynomial_regressor(z, None, None, 2, terms=("zz",))  # ablation without cross terms
    torch.testing.assert_close(solo, full[:, 18:27], rtol=0, atol=0)
    reordered = polynomial_regressor(z, v, None, 3, terms=("zz", "zv"))
    torch.testing.assert_close(
        reordered, torch.cat([polynomial_operator(z, z, 3), polynomial_operator(z, v, 3)], -1)
    )
    module = PolynomialRegressor(2, bias=True)
    assert module.n_features(3) == 28 == module(z, v, a).shape[-1]
    assert PolynomialRegressor(3, terms=("zz",)).n_features(4) == 16
    torch.testing.assert_close(module(z, v, a), full, rtol=0, atol=0)


def test_linear_regressor():
    z, _, _ = sample(4)
    out = linear_regressor(z)
    assert out.shape == (7, 5)
    torch.testing.assert_close(out[:, :4], z, rtol=0, atol=0)
    assert bool((out[:, 4] == 1).all())
    torch.testing.assert_close(linear_regressor(z, bias=False), z, rtol=0, atol=0)


@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_gradcheck_float64(degree):
    z, v, a = (t[:3].requires_grad_() for t in sample(3, seed=degree))
    assert torch.autograd.gradcheck(lambda z, a: polynomial_operator(z, a, degree), (z, a))
    assert torch.autograd.gradcheck(
        lambda z, v, a: polynomial_regressor(z, v, a, degree, bias=True), (z, v, a)
    )


def test_gradient_finite_at_zero():
    z = torch.zeros(1, 3, dtype=F64, requires_grad=True)
    polynomial_operator(z, z, 3).sum().backward()
    assert bool(torch.isfinite(z.grad).all())
    # d/dz_g of sum_{p,g} (z_g^2 + z_g z_p + z_p^2) at 0 is 0
    torch.testing.assert_close(z.grad, torch.zeros_like(z))


@pytest.mark.parametrize("terms", [POLYNOMIAL_TERMS, ("zz",), ("zv", "za")])
@pytest.mark.parametrize("bias", [False, True])
def test_torchscript_equals_eager(terms, bias):
    z, v, a = sample(4, seed=5)
    module = PolynomialRegressor(3, bias=bias, terms=terms)
    scripted = torch.jit.script(module)
    torch.testing.assert_close(scripted(z, v, a), module(z, v, a), rtol=0, atol=0)
    core = torch.jit.script(polynomial_operator_core)
    torch.testing.assert_close(core(z, a, 3), polynomial_operator(z, a, 3), rtol=0, atol=0)
    regressor_core = torch.jit.script(polynomial_regressor_core)
    torch.testing.assert_close(
        regressor_core(z, v, a, 3, bias, list(terms)), module(z, v, a), rtol=0, atol=0
    )


@settings(max_examples=30, deadline=None)
@given(
    batch=st.lists(st.integers(1, 3), max_size=3),
    n=st.integers(1, 5),
    degree=st.integers(1, 4),
    dtype=st.sampled_from([torch.float32, torch.float64]),
    seed=st.integers(0, 2**31 - 1),
)
def test_operator_shapes_and_dtypes(batch, n, degree, dtype, seed):
    generator = torch.Generator().manual_seed(seed)
    z, alpha = (torch.randn(*batch, n, generator=generator, dtype=dtype) for _ in range(2))
    out = polynomial_operator(z, alpha, degree)
    assert out.shape == (*batch, n * n) and out.dtype == dtype
    flat_z, flat_a = z.reshape(-1, n).double(), alpha.reshape(-1, n).double()
    expected = torch.tensor(
        [
            loop_operator(zi, ai, degree)
            for zi, ai in zip(flat_z.tolist(), flat_a.tolist(), strict=True)
        ],
        dtype=F64,
    )
    tolerance = 1e-5 if dtype == torch.float32 else 1e-12
    torch.testing.assert_close(
        out.double().reshape(-1, n * n), expected.reshape(-1, n * n), rtol=tolerance, atol=tolerance
    )


def _vectors():
    return torch.zeros(2, 3), torch.zeros(2, 3), torch.zeros(2, 3)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda z, v, a: polynomial_operator(z, a, 0), "degree must be >= 1"),
        (lambda z, v, a: polynomial_operator(z, a, 2.0), "degree must be an integer"),
        (lambda z, v, a: polynomial_operator(z, a, True), "degree must be an integer"),
        (lambda z, v, a: polynomial_operator(z, a[:, :2], 2), "share one shape"),
        (lambda z, v, a: polynomial_operator(z, a.double(), 2), "share one dtype"),
        (lambda z, v, a: polynomial_operator(z[:, :0], a[:, :0], 2), r"n >= 1"),
        (lambda z, v, a: polynomial_operator(z[0, 0], a[0, 0], 2), r"n >= 1"),
        (lambda z, v, a: polynomial_operator(z.long(), a.long(), 2), "floating dtype"),
        (lambda z, v, a: polynomial_operator(z.fill_(math.nan), a, 2), "z contains NaN or inf"),
        (lambda z, v, a: polynomial_regressor(z, v, a.fill_(math.inf), 2), "a contains NaN or inf"),
        (lambda z, v, a: polynomial_regressor(z, None, a, 2), "'zv' but v is None"),
        (lambda z, v, a: polynomial_regressor(z, v, None, 2), "'za' but a is None"),
        (lambda z, v, a: polynomial_regressor(z, v, a, 2, terms=("zz", "zx")), "valid terms"),
        (lambda z, v, a: polynomial_regressor(z, v, a, 2, terms=("zz", "zz")), "not repeat"),
        (lambda z, v, a: polynomial_regressor(z, v, a, 2, terms=()), "at least one block"),
        (lambda z, v, a: polynomial_regressor(z, v, a, 2, terms="zz"), "tuple of block names"),
        (lambda z, v, a: PolynomialRegressor(0), "degree must be >= 1"),
        (lambda z, v, a: PolynomialRegressor(2, terms=("xx",)), "valid terms"),
        (lambda z, v, a: PolynomialRegressor(2)(z, v[:1], a), "share one shape"),
        (lambda z, v, a: PolynomialRegressor(2)(z, None, a), "'zv' but v is None"),
        (lambda z, v, a: linear_regressor(z.fill_(math.nan)), "z contains NaN or inf"),
    ],
)
def test_invalid_input_raises_value_error(call, message):
    with pytest.raises(ValueError, match=message):
        call(*_vectors())


def test_unused_inputs_are_not_checked():
    z, v, a = _vectors()
    out = polynomial_regressor(z, v[:1], None, 2, terms=("zz",))  # v unused: its shape is moot
    assert out.shape == (2, 9)
