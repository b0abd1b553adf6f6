"""RLSDFFOptimizer against RLSDFF.fit, a bounded trace, state round trips and finite differences."""

import io

import numpy as np
import pytest
import torch
from torch import nn

from torch_it2pf.optim import RLSDFF, RLSDFFOptimizer, global_regressor, split_global
from torch_it2pf.polynomial import PolynomialOperatorLayer

F64 = torch.float64


def _problem(seed: int, n: int, l: int, p: int, d: int):
    gen = torch.Generator().manual_seed(seed)
    z = torch.randn(n, d, generator=gen, dtype=F64)
    truth = torch.randn(l, p, d, generator=gen, dtype=F64)
    w = torch.rand(n, l, generator=gen, dtype=F64)
    w[torch.rand(n, l, generator=gen, dtype=F64) < 0.2] = 0.0
    lam = w / w.sum(1, keepdim=True).clamp_min(1e-12)
    y = torch.einsum("nj,jpd,nd->np", lam, truth, z) + 0.1 * torch.randn(
        n, p, generator=gen, dtype=F64
    )
    return z, y, w


def _reference(module: RLSDFF, z, y, w):
    with torch.no_grad():
        return module.fit(z, y, w)


def _optimizer(module: RLSDFF, param: torch.Tensor, **kwargs) -> RLSDFFOptimizer:
    """The optimizer with exactly the module's mapped hyperparameters."""
    return RLSDFFOptimizer(
        [param],
        beta0=module.beta0.detach(),
        beta_star=module.beta_star.detach(),
        delta=module.delta.detach(),
        max_trace_ratio=module.max_trace_ratio,
        **kwargs,
    )


@pytest.mark.parametrize("weighted", [True, False])
def test_steps_over_a_sequence_equal_fit_with_the_trace_bound_binding(weighted):
    n, l, p, d = 400, 3, 2, 5
    z, y, w = _problem(0, n, l, p, d)
    z[:, 4] = 0.0  # never excited: with strong forgetting the trace bound must bind
    if not weighted:
        w = torch.ones(n, l, dtype=F64)
    module = RLSDFF(l, d, p, beta0=0.8, beta_star=50.0, delta=10.0)
    ref = _reference(module, z, y, w)
    cap = module.max_trace_ratio * d * float(module.delta.detach())
    traces = torch.diagonal(ref.P, dim1=1, dim2=2).sum(-1)
    assert float(traces.max()) == pytest.approx(cap, rel=1e-12)  # the bound binds
    unbounded = _reference(
        RLSDFF(l, d, p, beta0=0.8, beta_star=50.0, delta=10.0, max_trace_ratio=1e300), z, y, w
    )
    assert float((unbounded.H - ref.H).abs().max()) > 1e-3  # and changes the estimate

    param = nn.Parameter(torch.zeros(l, p, d, dtype=F64))
    opt = _optimizer(module, param)
    for start, stop in ((0, 1), (1, 150), (150, 151), (151, n)):  # one sample, batches, in order
        if stop - start == 1:  # one sample given unbatched
            opt.step(z[start], y[start], w[start] if weighted else None)
        else:
            opt.step(z[start:stop], y[start:stop], w[start:stop] if weighted else None)
    torch.testing.assert_close(param.data, ref.H, rtol=0, atol=1e-12)
    torch.testing.assert_close(opt.state[param]["P"], ref.P, rtol=0, atol=1e-12)
    assert opt.state[param]["samples"] == n
    state = opt.rls_state()
    torch.testing.assert_close(state.H, ref.H, rtol=0, atol=1e-12)


def test_float_hyperparameters_and_a_closure_give_the_same_fit():
    z, y, w = _problem(1, 120, 2, 3, 4)
    ref = _reference(RLSDFF(2, 4, 3, beta0=0.9, beta_star=2.0, delta=50.0), z, y, w)
    param = nn.Parameter(torch.zeros(2, 3, 4, dtype=F64))
    opt = RLSDFFOptimizer([param], beta0=0.9, beta_star=2.0, delta=50.0)
    samples = iter(range(120))

    def closure():
        i = next(samples)
        return z[i], y[i], w[i]

    for _ in range(120):
        opt.step(closure=closure)
    # floats vs the module's softplus/sigmoid round trip of the same values: 1e-12
    torch.testing.assert_close(param.data, ref.H, rtol=0, atol=1e-12)
    torch.testing.assert_close(opt.state[param]["P"], ref.P, rtol=0, atol=1e-12)


def test_global_mode_equals_fit_on_the_global_regressor():
    n, l, p, d = 150, 3, 2, 4
    z, y, w = _problem(6, n, l, p, d)
    z[:, 3] = 0.0  # never excited: the trace bound binds
    module = RLSDFF(1, l * d, p, beta0=0.85, beta_star=50.0, delta=10.0)
    ref = _reference(module, global_regressor(z, w), y, torch.ones(n, 1, dtype=F64))
    assert float(torch.diagonal(ref.P[0]).sum()) == pytest.approx(l * d * 10.0, rel=1e-12)
    param = nn.Parameter(torch.zeros(l, p, d, dtype=F64))
    opt = _optimizer(module, param, mode="global")
    opt.step(z[:70], y[:70], w[:70])
    for i in range(70, n):
        opt.step(z[i], y[i], w[i])
    torch.testing.assert_close(param.data, split_global(ref.H, l), rtol=0, atol=1e-12)
    torch.testing.assert_close(opt.state[param]["P"], ref.P, rtol=0, atol=1e-12)
    assert opt.rls_state().P.shape == (1, l * d, l * d)


def test_a_linear_layer_weight_is_one_rule():
    z, y, _ = _problem(2, 80, 1, 2, 3)
    ref = _reference(
        RLSDFF(1, 3, 2, beta0=0.95, beta_star=1.0, delta=20.0), z, y, torch.ones(80, 1, dtype=F64)
    )
    linear = nn.Linear(3, 2, bias=False, dtype=F64)
    with torch.no_grad():
        linear.weight.zero_()
    opt = RLSDFFOptimizer(linear.parameters(), beta0=0.95, beta_star=1.0, delta=20.0)
    opt.step(z, y)
    torch.testing.assert_close(linear.weight.data, ref.H[0], rtol=0, atol=1e-12)
    torch.testing.assert_close(
        linear(z), torch.einsum("pd,nd->np", ref.H[0], z), rtol=0, atol=1e-12
    )


def test_state_dict_round_trip_mid_stream_continues_bit_for_bit():
    n, l, p, d = 90, 2, 3, 4
    z, y, w = _problem(3, n, l, p, d)
    kwargs = {"beta0": 0.9, "beta_star": 3.0, "delta": 30.0}

    def fresh():
        param = nn.Parameter(torch.zeros(l, p, d, dtype=F64))
        return param, RLSDFFOptimizer([param], **kwargs)

    whole, whole_opt = fresh()
    for i in range(n):
        whole_opt.step(z[i], y[i], w[i])

    first, opt = fresh()
    for i in range(n // 2):
        opt.step(z[i], y[i], w[i])
    buffer = io.BytesIO()
    torch.save({"param": first.detach(), "optim": opt.state_dict()}, buffer)
    buffer.seek(0)
    saved = torch.load(buffer, weights_only=True)
    resumed, opt2 = fresh()
    with torch.no_grad():
        resumed.copy_(saved["param"])
    opt2.load_state_dict(saved["optim"])
    assert opt2.state[resumed]["samples"] == n // 2
    for i in range(n // 2, n):
        opt2.step(z[i], y[i], w[i])
    assert torch.equal(resumed.data, whole.data)
    assert torch.equal(opt2.state[resumed]["P"], whole_opt.state[whole]["P"])
    assert not torch.equal(resumed.data, first.data)  # the second half did move the estimate
    other = RLSDFFOptimizer(
        [nn.Parameter(torch.zeros(l, p, d + 1, dtype=F64))], mode="global", **kwargs
    )
    with pytest.raises(ValueError, match=r"state P must have shape \(2, 5, 5\)"):
        other.load_state_dict(saved["optim"])  # another layer's state
    assert other.param_groups[0]["mode"] == "global" and not other.state  # left as it was


def test_online_adaptation_tracks_a_changed_law_only_with_forgetting():
    """A stream whose target law switches half way (the operator takes over the follower)."""
    gen = torch.Generator().manual_seed(4)
    n, d = 2000, 3
    z = torch.randn(n, d, generator=gen, dtype=F64)
    before = torch.tensor([[1.0, -1.0, 0.5]], dtype=F64)
    after = torch.tensor([[-0.5, 2.0, 1.0]], dtype=F64)
    law = torch.where(torch.arange(n).unsqueeze(-1) < n // 2, 0.0, 1.0)
    y = (1 - law) * (z @ before.T) + law * (z @ after.T)
    y = y + 0.05 * torch.randn(n, 1, generator=gen, dtype=F64)
    estimates = {}
    for name, beta0 in (("forgetting", 0.95), ("plain", 1.0)):
        param = nn.Parameter(torch.zeros(1, d, dtype=F64))
        opt = RLSDFFOptimizer([param], beta0=beta0, beta_star=10.0, delta=100.0)
        for i in range(n):  # targets arrive one at a time
            opt.step(z[i], y[i])
        estimates[name] = param.data
    assert float((estimates["forgetting"] - after).abs().max()) < 0.05
    assert float((estimates["plain"] - after).abs().max()) > 0.3


def test_gradients_through_unrolled_steps_match_central_differences():
    n, l, p, n_in = 30, 2, 1, 2
    gen = torch.Generator().manual_seed(5)
    z, v, a = torch.randn(3, n, n_in, generator=gen, dtype=F64).unbind(0)
    lower = 0.5 * torch.rand(n, l, generator=gen, dtype=F64)
    upper = lower + 0.5 * torch.rand(n, l, generator=gen, dtype=F64)
    layer = PolynomialOperatorLayer(n_in, p, l, degree=1, reducer="soft", temperature=0.1)
    regressors = layer.regressor(z, v, a)
    y = regressors[:, :3].sum(-1, keepdim=True) + 0.1 * torch.randn(n, p, generator=gen, dtype=F64)
    weights = 0.5 * (lower + upper) / (lower + upper).sum(-1, keepdim=True)
    beta0 = torch.tensor(0.9, dtype=F64, requires_grad=True)
    beta_star = torch.tensor(0.7, dtype=F64, requires_grad=True)
    delta = torch.tensor(5.0, dtype=F64, requires_grad=True)

    def loss(b0, bs, dl) -> torch.Tensor:
        with torch.no_grad():
            layer.consequents.zero_()
        opt = RLSDFFOptimizer(
            [layer.consequents], beta0=b0, beta_star=bs, delta=dl, differentiable=True
        )
        for start in range(0, 20, 5):
            opt.step(
                regressors[start : start + 5], y[start : start + 5], weights[start : start + 5]
            )
        h = opt.rls_state().H
        out = layer(z[20:], v[20:], a[20:], lower[20:], upper[20:], consequents=h)
        return (out.y - y[20:]).square().mean()

    value = loss(beta0, beta_star, delta)
    grads = torch.autograd.grad(value, (beta0, beta_star, delta))
    assert layer.consequents.grad is None  # the parameter only receives values
    step = 1e-6
    point = [beta0.detach(), beta_star.detach(), delta.detach()]
    for k, grad in enumerate(grads):
        up, down = list(point), list(point)
        up[k], down[k] = point[k] + step, point[k] - step
        numeric = (float(loss(*up).detach()) - float(loss(*down).detach())) / (2 * step)
        assert float(grad) == pytest.approx(numeric, rel=1e-6, abs=1e-10)
        assert float(grad) != 0.0
    # the differentiable recursion computes the same numbers as the plain one
    plain = nn.Parameter(torch.zeros_like(layer.consequents))
    opt = RLSDFFOptimizer([plain], beta0=0.9, beta_star=0.7, delta=5.0)
    opt.step(regressors[:20], y[:20], weights[:20])
    loss(beta0, beta_star, delta)
    assert torch.equal(plain.data, layer.consequents.data)


@pytest.mark.parametrize("mode", ["local", "global"])
def test_gradients_equal_those_of_rlsdff_fit_for_its_raw_parameters(mode):
    """Tuning through the optimizer (hyperparameters = RLSDFF's mapped raw parameters) gives the
    gradients of tuning through RLSDFF.fit."""
    n, l, p, d = 25, 2, 2, 3
    z, y, w = _problem(7, n, l, p, d)
    local = mode == "local"
    module = RLSDFF(
        l if local else 1, d if local else l * d, p, beta0=0.9, beta_star=0.8, delta=4.0
    )
    probe = torch.randn(l, p, d, dtype=F64, generator=torch.Generator().manual_seed(1))
    raw = [module.raw_beta0, module.raw_beta_star, module.raw_delta]
    if local:
        h_fit = module.fit(z, y, w).H
    else:
        h_fit = split_global(
            module.fit(global_regressor(z, w), y, torch.ones(n, 1, dtype=F64)).H, l
        )
    expected = torch.autograd.grad((h_fit * probe).sum(), raw)
    opt = RLSDFFOptimizer(
        [nn.Parameter(torch.zeros(l, p, d, dtype=F64))],
        beta0=module.beta0,
        beta_star=module.beta_star,
        delta=module.delta,
        max_trace_ratio=module.max_trace_ratio,
        differentiable=True,
        mode=mode,
    )
    opt.step(z[:10], y[:10], w[:10])
    opt.step(z[10:], y[10:], w[10:])
    got = torch.autograd.grad((opt.rls_state().H * probe).sum(), raw)
    for a, b in zip(got, expected, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-14)
        assert float(b) != 0.0


def test_bad_input_raises_clear_errors():
    param = nn.Parameter(torch.zeros(2, 1, 3, dtype=F64))
    with pytest.raises(ValueError, match="exactly one parameter"):
        RLSDFFOptimizer([param, nn.Parameter(torch.zeros(1, 3, dtype=F64))])
    with pytest.raises(ValueError, match="shape"):
        RLSDFFOptimizer([nn.Parameter(torch.zeros(3, dtype=F64))])
    with pytest.raises(ValueError, match="beta0"):
        RLSDFFOptimizer([param], beta0=1.5)
    with pytest.raises(ValueError, match="beta_star"):
        RLSDFFOptimizer([param], beta_star=torch.tensor(-1.0))
    with pytest.raises(ValueError, match="delta"):
        RLSDFFOptimizer([param], delta=0.0)
    with pytest.raises(ValueError, match="unknown RLS mode 'blended'; valid modes: local, global"):
        RLSDFFOptimizer([param], mode="blended")
    opt = RLSDFFOptimizer([param])
    z, y, w = torch.ones(4, 3, dtype=F64), torch.ones(4, 1, dtype=F64), torch.ones(4, 2, dtype=F64)
    with pytest.raises(ValueError, match="weights must lie"):
        opt.step(z, y, 2 * w)
    with pytest.raises(ValueError, match="targets must have shape"):
        opt.step(z, torch.ones(4, 2, dtype=F64), w)
    with pytest.raises(ValueError, match="dtype"):
        opt.step(z.float(), y, w)
    with pytest.raises(ValueError, match="NaN"):
        opt.step(z * np.nan, y, w)
    with pytest.raises(ValueError, match="not both"):
        opt.step(z, y, w, closure=lambda: (z, y, w))
    with pytest.raises(ValueError, match="needs regressors"):
        opt.step()
    assert torch.equal(param.data, torch.zeros_like(param))  # nothing was half-applied
