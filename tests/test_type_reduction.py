"""Tests for centre-of-sets type reduction (paper eq 21-23).

The reference is brute-force enumeration of the 2^R vertices of the firing box: the weighted
average is a linear-fractional function of the weights, so its extremes over the box are attained
at vertices. Vertices with a zero denominator are skipped; a sample where nothing fires falls back
to the unweighted mean, as documented.
"""

import io
import itertools
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torch_it2pf.type_reduction import (
    TYPE_REDUCTION_METHODS,
    TypeReducer,
    crisp_output,
    karnik_mendel,
    reduce_exact,
    reduce_soft,
    type_reduce,
)

F64 = torch.float64
TINY_TEMPERATURE = 1e-14  # soft error <= tau * log(11) ~ 2.4e-14, far below the 1e-12 tolerance


def brute_force(y, w_lower, w_upper):
    """Min and max of the weighted average over every vertex of the box, vectorised."""
    y, w_lower, w_upper = torch.broadcast_tensors(y, w_lower, w_upper)
    n_rules = y.shape[-1]
    vertices = torch.tensor(list(itertools.product([False, True], repeat=n_rules)))
    weights = torch.where(vertices, w_upper.unsqueeze(-2), w_lower.unsqueeze(-2))
    numerator = (weights * y.unsqueeze(-2)).sum(-1)
    denominator = weights.sum(-1)
    valid = denominator > 0
    ratio = numerator / torch.where(valid, denominator, torch.ones_like(denominator))
    y_l = torch.where(valid, ratio, math.inf).amin(-1)
    y_r = torch.where(valid, ratio, -math.inf).amax(-1)
    nothing_fires = ~valid.any(-1)
    mean = y.mean(-1)
    return torch.where(nothing_fires, mean, y_l), torch.where(nothing_fires, mean, y_r)


def random_cases(n_cases, n_rules, generator, dtype=F64):
    """Random rule bases with tied outputs, zero lower weights, point intervals and dead rules."""
    shape = (n_cases, n_rules)

    def rand():
        return torch.rand(shape, generator=generator, dtype=F64)

    y = 10 * rand() - 5
    tied_rows = rand()[:, :1] < 0.3
    y = torch.where(tied_rows, torch.randint(-2, 3, shape, generator=generator).to(F64), y)
    a, b = rand(), rand()
    w_lower, w_upper = torch.minimum(a, b), torch.maximum(a, b)
    w_lower = torch.where(rand()[:, :1] < 0.2, 0.0, w_lower)  # whole rows of zero lower weights
    w_lower = torch.where(rand() < 0.1, 0.0, w_lower)
    w_upper = torch.where(rand() < 0.05, w_lower, w_upper)  # point intervals (type-1 rules)
    dead = rand() < 0.05
    w_lower, w_upper = torch.where(dead, 0.0, w_lower), torch.where(dead, 0.0, w_upper)
    silent = rand()[:, :1] < 0.01  # nothing fires
    w_lower, w_upper = torch.where(silent, 0.0, w_lower), torch.where(silent, 0.0, w_upper)
    return y.to(dtype), w_lower.to(dtype), w_upper.to(dtype)


def reduce(method, y, w_lower, w_upper, temperature=TINY_TEMPERATURE):
    return karnik_mendel(
        y, w_lower, w_upper, method=method, temperature=temperature if method == "soft" else None
    )


@pytest.fixture(scope="module")
def cases():
    generator = torch.Generator().manual_seed(1234)
    return [random_cases(1000, n_rules, generator) for n_rules in range(1, 11)]


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_matches_vertex_enumeration(method, cases):
    for y, w_lower, w_upper in cases:  # 10 x 1000 cases, R = 1..10
        expected_l, expected_r = brute_force(y, w_lower, w_upper)
        y_l, y_r = reduce(method, y, w_lower, w_upper)
        torch.testing.assert_close(y_l, expected_l, rtol=0, atol=1e-12)
        torch.testing.assert_close(y_r, expected_r, rtol=0, atol=1e-12)


def wide_cases(n_cases, n_rules, generator):
    """Firing bounds log-uniform over 1e-20..1e9, so one rule can outweigh another by 1e29."""
    shape = (n_cases, n_rules)
    exponents = -20 + 29 * torch.rand((2,) + shape, generator=generator, dtype=F64)
    a, b = 10.0**exponents
    w_lower, w_upper = torch.minimum(a, b), torch.maximum(a, b)
    w_lower = torch.where(torch.rand(shape, generator=generator, dtype=F64) < 0.2, 0.0, w_lower)
    y = 200 * torch.rand(shape, generator=generator, dtype=F64) - 100
    return y, w_lower, w_upper


@pytest.mark.parametrize("method", ["km", "ekm", "exact"])
def test_wide_range_weights_match_vertex_enumeration(method):
    """KM and EKM must not stop at a switch point that only rounding makes look converged."""
    generator = torch.Generator().manual_seed(16)
    for n_rules in (2, 3, 5, 8):
        y, w_lower, w_upper = wide_cases(4000, n_rules, generator)
        expected_l, expected_r = brute_force(y, w_lower, w_upper)
        y_l, y_r = reduce(method, y, w_lower, w_upper)
        torch.testing.assert_close(y_l, expected_l, rtol=0, atol=1e-11)
        torch.testing.assert_close(y_r, expected_r, rtol=0, atol=1e-11)


@pytest.mark.parametrize("method", ["km", "ekm", "exact"])
def test_wide_range_example_from_issue_16(method):
    """Rule 2 outweighs rule 1 by 1e14 at the upper bound; y_r is rule 1's output alone."""
    y = torch.tensor([-68.9328, -69.1887], dtype=F64)
    w_lower = torch.tensor([5.0767e-6, 0.0], dtype=F64)
    w_upper = torch.tensor([1.1005e-5, 1.5024e9], dtype=F64)
    y_l, y_r = reduce(method, y, w_lower, w_upper)
    assert float(y_r) == -68.9328
    assert abs(float(y_l) + 69.1887) < 1e-12


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_hand_computed_cases(method):
    # zero lower weights and a dead first rule: the weighted average of 2 and 3 only
    y, w_lower = torch.tensor([1.0, 2.0, 3.0], dtype=F64), torch.zeros(3, dtype=F64)
    w_upper = torch.tensor([0.0, 1.0, 1.0], dtype=F64)
    assert [float(v) for v in reduce(method, y, w_lower, w_upper)] == pytest.approx([2.0, 3.0])
    # a vanishing first weight: incremental EKM sums would lose it to cancellation
    y, w_lower = torch.arange(4, dtype=F64), torch.zeros(4, dtype=F64)
    w_upper = torch.tensor([1e-15, 1.0, 1.0, 1.0], dtype=F64)
    y_l, y_r = reduce(method, y, w_lower, w_upper)
    assert abs(float(y_l)) <= 1e-12 and abs(float(y_r) - 3.0) <= 1e-12
    # two rules with crisp weights: y_l = y_r = the ordinary weighted average
    y, w = torch.tensor([0.0, 4.0], dtype=F64), torch.tensor([3.0, 1.0], dtype=F64)
    assert [float(v) for v in reduce(method, y, w, w)] == pytest.approx([1.0, 1.0], abs=1e-12)


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_nothing_fires_gives_unweighted_mean_and_finite_gradients(method):
    y = torch.tensor([[1.0, 2.0, 6.0], [1.0, 2.0, 6.0]], dtype=F64, requires_grad=True)
    w_lower = torch.zeros(2, 3, dtype=F64, requires_grad=True)
    w_upper = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5]], dtype=F64, requires_grad=True)
    y_l, y_r = reduce(method, y, w_lower, w_upper)
    assert y_l.tolist() == pytest.approx([3.0, 6.0]) and y_r.tolist() == pytest.approx([3.0, 6.0])
    (y_l + y_r).sum().backward()
    for tensor in (y, w_lower, w_upper):
        assert bool(torch.isfinite(tensor.grad).all())
    assert y.grad[0].tolist() == pytest.approx([2 / 3] * 3)


@pytest.mark.parametrize("temperature", [1e-6, 1e-3, 1e-2, 0.1, 1.0])
def test_soft_within_documented_bound_of_exact(temperature, cases):
    worst = 0.0
    for y, w_lower, w_upper in cases:
        bound = temperature * math.log(y.shape[-1] + 1)
        exact_l, exact_r = reduce_exact(y, w_lower, w_upper)
        soft_l, soft_r = reduce("soft", y, w_lower, w_upper, temperature)
        for gap in (soft_l - exact_l, exact_r - soft_r):  # soft endpoints lie inside
            assert float(gap.min()) >= -1e-12
            assert float(gap.max()) <= bound + 1e-12
            worst = max(worst, float(gap.max()) / bound)
    assert worst > 0.01  # the soft reducer really is soft: the bound is not vacuous


def test_soft_converges_to_exact_and_crisp_error_shrinks(cases):
    y, w_lower, w_upper = cases[5]
    exact = crisp_output(*reduce_exact(y, w_lower, w_upper))
    errors = [
        float((crisp_output(*reduce("soft", y, w_lower, w_upper, t)) - exact).abs().max())
        for t in (1.0, 0.1, 0.01, 1e-3, 1e-4)
    ]
    assert all(later < earlier for earlier, later in zip(errors, errors[1:], strict=False))
    assert errors[-1] <= 1e-4 * math.log(7)


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_gradcheck_float64(method):
    generator = torch.Generator().manual_seed(7)
    y = torch.randn(4, 5, generator=generator, dtype=F64).requires_grad_()
    w_lower = (0.1 + 0.4 * torch.rand(4, 5, generator=generator, dtype=F64)).requires_grad_()
    w_upper = (0.6 + 0.4 * torch.rand(4, 5, generator=generator, dtype=F64)).requires_grad_()
    inputs = [y, w_lower, w_upper]
    if method == "soft":
        inputs.append(torch.tensor(0.3, dtype=F64, requires_grad=True))

        def fn(y, lo, hi, t):
            return karnik_mendel(y, lo, hi, method="soft", temperature=t)
    else:

        def fn(y, lo, hi):
            return karnik_mendel(y, lo, hi, method=method)

    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-8)
    fn(*inputs)[0].sum().backward()
    assert float(w_lower.grad.abs().sum()) > 0 and float(w_upper.grad.abs().sum()) > 0


def test_soft_temperature_is_trainable_and_positive():
    module = TypeReducer("soft", temperature=0.5).double()
    assert float(module.temperature.detach()) == pytest.approx(0.5)
    generator = torch.Generator().manual_seed(3)
    y, w_lower, w_upper = random_cases(64, 5, generator)
    target = crisp_output(*reduce_exact(y, w_lower, w_upper))
    optimizer = torch.optim.Adam(module.parameters(), lr=0.5)
    for _ in range(30):
        optimizer.zero_grad()
        loss = (module(y, w_lower, w_upper)[0] - target).square().mean()
        loss.backward()
        optimizer.step()
    assert 0 < float(module.temperature.detach()) < 0.5  # pulled towards 0, never through it


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_torchscript_equals_eager(method):
    generator = torch.Generator().manual_seed(11)
    y, w_lower, w_upper = random_cases(200, 6, generator)
    module = TypeReducer(method, temperature=0.05 if method == "soft" else None).double()
    scripted = torch.jit.script(module)
    buffer = io.BytesIO()
    torch.jit.save(scripted, buffer)
    buffer.seek(0)
    loaded = torch.jit.load(buffer)
    eager_out = module(y, w_lower, w_upper)
    for out in (scripted(y, w_lower, w_upper), loaded(y, w_lower, w_upper)):
        for got, expected in zip(out, eager_out, strict=True):
            torch.testing.assert_close(got, expected, rtol=0, atol=0)


def test_scripted_cores_equal_eager():
    generator = torch.Generator().manual_seed(12)
    y, w_lower, w_upper = random_cases(100, 4, generator)
    temperature = torch.tensor(0.1, dtype=F64)
    for core, extra in ((reduce_exact, ()), (reduce_soft, (temperature,))):
        scripted = torch.jit.script(core)
        for got, expected in zip(
            scripted(y, w_lower, w_upper, *extra), core(y, w_lower, w_upper, *extra), strict=True
        ):
            torch.testing.assert_close(got, expected, rtol=0, atol=0)


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_blocked_batches_equal_one_pass(method):
    generator = torch.Generator().manual_seed(13)
    y, w_lower, w_upper = (t.reshape(5, 60, 3) for t in random_cases(300, 3, generator))
    y = y.requires_grad_()
    temperature = None
    if method == "soft":  # one temperature per sample, which the blocks must slice along
        temperature = 0.01 + torch.rand(5, 60, generator=generator, dtype=F64)
    one_pass = type_reduce(method, y, w_lower, w_upper, temperature, block_elements=10**9)
    blocked = type_reduce(method, y, w_lower, w_upper, temperature, block_elements=21)
    for got, expected in zip(blocked, one_pass, strict=True):
        assert got.shape == (5, 60)
        torch.testing.assert_close(got, expected, rtol=0, atol=0)
    (gradient,) = torch.autograd.grad(blocked[0].sum() + blocked[1].sum(), y)
    (expected_gradient,) = torch.autograd.grad(one_pass[0].sum() + one_pass[1].sum(), y)
    torch.testing.assert_close(gradient, expected_gradient, rtol=0, atol=1e-15)


def test_module_returns_crisp_midpoint():
    y = torch.tensor([[0.0, 1.0, 2.0]], dtype=F64)
    w_lower, w_upper = torch.full_like(y, 0.2), torch.full_like(y, 0.9)
    y_crisp, y_l, y_r = TypeReducer()(y, w_lower, w_upper)
    torch.testing.assert_close(y_crisp, 0.5 * (y_l + y_r))
    torch.testing.assert_close((y_l, y_r), brute_force(y, w_lower, w_upper), rtol=0, atol=1e-12)


def _good():
    return (torch.tensor([[0.0, 1.0]]), torch.tensor([[0.2, 0.3]]), torch.tensor([[0.5, 0.6]]))


@pytest.mark.parametrize(
    ("mutate", "kwargs", "message"),
    [
        (None, {"method": "cog"}, "valid methods: km, ekm, exact, soft"),
        ((1, torch.tensor([[-0.1, 0.3]])), {}, "w_lower has negative entries"),
        ((1, torch.tensor([[0.7, 0.3]])), {}, r"w_lower > w_upper in 1 entries"),
        ((0, torch.tensor([[math.nan, 1.0]])), {}, "y contains NaN or inf"),
        ((1, torch.tensor([[0.2, math.inf]])), {}, "w_lower contains NaN or inf"),
        ((2, torch.tensor([[0.5, math.nan]])), {}, "w_upper contains NaN or inf"),
        ((2, torch.ones(3, 3)), {}, "shapes do not broadcast"),
        ((1, torch.ones(1, 3)), {}, "shapes do not broadcast"),
        ((0, torch.tensor([[0, 1]])), {}, "y must have a floating dtype"),
        ((2, torch.ones(1, 2, dtype=F64)), {}, "must share a dtype"),
        ((0, torch.tensor(1.0)), {}, "trailing rule dimension"),
        (None, {"method": "soft"}, "needs a temperature"),
        (None, {"method": "soft", "temperature": 0.0}, "finite and > 0"),
        (None, {"method": "soft", "temperature": -1.0}, "finite and > 0"),
        (None, {"method": "soft", "temperature": math.nan}, "finite and > 0"),
        (None, {"method": "soft", "temperature": torch.tensor([0.1, -0.1])}, "finite and > 0"),
        (None, {"method": "soft", "temperature": torch.ones(3)}, "does not broadcast to the batch"),
        (None, {"method": "exact", "temperature": 0.1}, "only used by method='soft'"),
    ],
)
def test_invalid_input_raises_value_error(mutate, kwargs, message):
    args = list(_good())
    if mutate is not None:
        args[mutate[0]] = mutate[1]
    with pytest.raises(ValueError, match=message):
        karnik_mendel(*args, **kwargs)


def test_finiteness_check_is_exact_when_the_sum_overflows():
    weights = torch.ones(3, dtype=F64)
    overflowing = torch.tensor([1e308, 1e308, -1e308], dtype=F64)  # finite, but the sum is inf
    karnik_mendel(overflowing, weights, weights)  # accepted: no entry is NaN or inf
    with pytest.raises(ValueError, match="y contains NaN or inf"):
        karnik_mendel(torch.tensor([math.inf, -math.inf, 0.0], dtype=F64), weights, weights)


def test_empty_rule_dimension_and_module_errors():
    empty = torch.zeros(2, 0)
    with pytest.raises(ValueError, match="at least one rule"):
        karnik_mendel(empty, empty, empty)
    with pytest.raises(ValueError, match="valid methods: km, ekm, exact, soft"):
        TypeReducer("nie")
    with pytest.raises(ValueError, match="needs a temperature"):
        TypeReducer("soft")
    with pytest.raises(ValueError, match="finite and > 0"):
        TypeReducer("soft", temperature=-0.5)
    with pytest.raises(ValueError, match="w_lower > w_upper"):
        TypeReducer("km")(*_good()[:1], torch.ones(1, 2), torch.zeros(1, 2))
    with pytest.raises(TypeError, match="must be a torch.Tensor"):
        karnik_mendel([0.0, 1.0], *_good()[1:])


@settings(max_examples=40, deadline=None)
@given(
    batch=st.lists(st.integers(1, 3), min_size=0, max_size=3),
    n_rules=st.integers(1, 6),
    dtype=st.sampled_from([torch.float32, torch.float64]),
    broadcast_weights=st.booleans(),
    seed=st.integers(0, 2**31 - 1),
)
def test_properties_over_shapes_and_dtypes(batch, n_rules, dtype, broadcast_weights, seed):
    generator = torch.Generator().manual_seed(seed)
    count = math.prod(batch)
    y, w_lower, w_upper = (
        t.reshape(*batch, n_rules) for t in random_cases(count, n_rules, generator, dtype)
    )
    if broadcast_weights and batch:  # one firing interval per sample shared across a batch axis
        w_lower, w_upper = w_lower[..., :1, :], w_upper[..., :1, :]
    expected_l, expected_r = brute_force(y.double(), w_lower.double(), w_upper.double())
    tolerance = 50 * n_rules * torch.finfo(dtype).eps * 5
    permutation = torch.randperm(n_rules, generator=generator)
    for method in ("km", "ekm", "exact"):
        y_l, y_r = reduce(method, y, w_lower, w_upper)
        assert y_l.shape == y_r.shape == tuple(batch) and y_l.dtype == dtype
        torch.testing.assert_close(y_l.double(), expected_l, rtol=0, atol=tolerance)
        torch.testing.assert_close(y_r.double(), expected_r, rtol=0, atol=tolerance)
        assert bool((y_l <= y_r + tolerance).all())  # zero-width intervals: equal up to rounding
        # invariances: rule order, a common weight scale, a shift of every output
        shuffled = reduce(
            method, y[..., permutation], w_lower[..., permutation], w_upper[..., permutation]
        )
        scaled = reduce(method, y + 1.5, 4 * w_lower, 4 * w_upper)
        torch.testing.assert_close(shuffled, (y_l, y_r), rtol=0, atol=tolerance)
        torch.testing.assert_close(scaled, (y_l + 1.5, y_r + 1.5), rtol=0, atol=2 * tolerance)
