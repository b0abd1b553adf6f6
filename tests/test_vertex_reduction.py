"""Vertex-enumeration type reduction (eq 21-22) against brute force over every vertex."""

import itertools

import pytest
import torch

from torch_it2pf.models._vertex_reduction import VERTEX_DELTA, reduce_vertices, vertex_matrix


def _brute_force(y, lower, upper):
    """Min and max of sum w y / sum w over the admissible vertices (nothing fires: the mean)."""
    n_rules = y.shape[-1]
    codes = torch.tensor(list(itertools.product([False, True], repeat=n_rules)))
    weights = torch.where(codes, upper.unsqueeze(-2), lower.unsqueeze(-2))  # (.., 2^R, R)
    fires = (upper > 0).any(-1, keepdim=True).unsqueeze(-1)
    weights = torch.where(fires, weights, torch.ones_like(weights))
    num = (weights * y.unsqueeze(-2)).sum(-1)
    den = weights.sum(-1)
    average = num / torch.where(den > 0, den, 1.0)
    inf = float("inf")
    return (
        torch.where(den > 0, average, inf).amin(-1),
        torch.where(den > 0, average, -inf).amax(-1),
    )


def _cases(n_rules, dtype, seed=0):
    generator = torch.Generator().manual_seed(seed + n_rules)
    shape = (200, 3, n_rules)
    y = torch.randn(shape, generator=generator, dtype=dtype)
    upper = torch.rand(shape, generator=generator, dtype=dtype)
    lower = upper * torch.rand(shape, generator=generator, dtype=dtype)
    lower[:60] = 0.0  # zero lower sums: vertices with a zero denominator
    upper[20:60, :, : n_rules // 2] = 0.0  # and rules that do not fire
    upper[60:70] = 0.0  # nothing fires
    lower[60:70] = 0.0
    y[70:80] = y[70:80, :, :1]  # ties
    return y, lower, upper


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("n_rules", [1, 3, 5, 8])
def test_equals_brute_force_eager_and_scripted(n_rules, dtype):
    y, lower, upper = _cases(n_rules, dtype)
    reference = _brute_force(y, lower, upper)
    vertices = vertex_matrix(n_rules, dtype)
    tolerance = 1e-12 if dtype == torch.float64 else 1e-5
    scripted = torch.jit.script(reduce_vertices)
    for reduce in (reduce_vertices, scripted):
        ours = reduce(y, lower, upper, vertices)
        for a, b in zip(ours, reference, strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=tolerance)


def test_float64_stand_in_only_in_the_upper_rows_where_the_last_vertex_has_a_one():
    s = vertex_matrix(3, torch.float64)
    plain = vertex_matrix(3, torch.float32).double()
    assert bool((s[:3] == plain[:3]).all())  # the lower rows stay 0/1
    delta = torch.tensor(VERTEX_DELTA, dtype=torch.float64)
    assert bool((s[3:] == torch.where(plain[3:] > 0, 1.0, delta)).all())


def test_tiny_weights_give_the_same_interval():
    """Scaling every weight leaves f unchanged: at 1e-130 the float64 stand-in does not show."""
    y, lower, upper = _cases(8, torch.float64, seed=1)
    vertices = vertex_matrix(8, torch.float64)
    base = reduce_vertices(y, lower, upper, vertices)
    for scale in (1e-50, 1e-130):
        scaled = reduce_vertices(y, scale * lower, scale * upper, vertices)
        for a, b in zip(scaled, base, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)


def test_nan_propagates():
    y, lower, upper = _cases(4, torch.float64)
    lower, y = lower.clone(), y.clone()
    lower[100, :, 1] = float("nan")
    y[101, 2, 3] = float("nan")
    y_l, y_r = reduce_vertices(y, lower, upper, vertex_matrix(4, torch.float64))
    assert bool(y_l[100].isnan().all() and y_r[100].isnan().all())
    assert bool(y_l[101, 2].isnan() and y_r[101, 2].isnan())
    assert bool(y_l[102:].isfinite().all())
