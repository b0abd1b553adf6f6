"""Tests of RLS with dynamic forgetting factor against closed forms and a NumPy transcription."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torch_it2pf.optim import RLSDFF, RLSState, global_regressor, split_global

F64 = torch.float64


def _problem(seed: int, n: int, l: int, p: int, d: int, zero_weights: bool = True):
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n, d))
    truth = rng.standard_normal((l, p, d))
    w = rng.uniform(0.0, 1.0, (n, l))
    if zero_weights:
        w[rng.uniform(size=(n, l)) < 0.2] = 0.0
    y = np.einsum("nj,jpd,nd->np", w / np.maximum(w.sum(1, keepdims=True), 1e-12), truth, z)
    y += 0.1 * rng.standard_normal((n, p))
    return z, y, w


def _numpy_rls_dff(z, y, w, beta0, beta_star, delta, cap):
    """Eq 12-14 with sample weights, rule by rule and sample by sample; also returns the betas."""
    n, d = z.shape
    l, p = w.shape[1], y.shape[1]
    h, cov = np.zeros((l, p, d)), np.stack([delta * np.eye(d)] * l)
    betas = np.zeros((n, l))
    for i in range(n):
        for j in range(l):
            e = y[i] - h[j] @ z[i]
            beta = 1.0 - w[i, j] * (1.0 - beta0) * np.tanh(beta_star * e @ e)
            pz = cov[j] @ z[i]
            den = beta + w[i, j] * pz @ z[i]
            h[j] = h[j] + np.outer(e, w[i, j] * pz / den)
            new = (cov[j] - w[i, j] * np.outer(pz, pz) / den) / beta
            cov[j] = new * min(1.0, cap / np.trace(new))
            betas[i, j] = beta
    return h, cov, betas


def _fit(module: RLSDFF, z, y, w) -> RLSState:
    t = torch.from_numpy
    with torch.no_grad():
        return module.fit(t(z), t(y), t(w))


def test_plain_rls_equals_weighted_batch_least_squares():
    z, y, w = _problem(0, n=80, l=3, p=3, d=6)
    delta = 50.0
    state = _fit(RLSDFF(3, 6, 3, beta_star=0.0, delta=delta), z, y, w)
    for j in range(3):
        sw = np.sqrt(w[:, j])[:, None]
        a = np.concatenate([sw * z, np.eye(6) / math.sqrt(delta)])
        b = np.concatenate([sw * y, np.zeros((6, 3))])
        expected = np.linalg.lstsq(a, b, rcond=None)[0].T
        np.testing.assert_allclose(state.H[j].numpy(), expected, rtol=0, atol=1e-8)
        np.testing.assert_allclose(
            state.P[j].numpy(), np.linalg.inv(a.T @ a), rtol=1e-8, atol=1e-12
        )


def test_saturated_forgetting_equals_exponentially_weighted_least_squares():
    """beta* -> inf saturates eq 14 at beta = beta0 (beta* = 0 would give beta = 1)."""
    n, d, p, beta0, delta = 60, 5, 2, 0.9, 10.0
    z, y, _ = _problem(1, n=n, l=1, p=p, d=d)
    w = np.ones((n, 1))
    module = RLSDFF(1, d, p, beta0=beta0, beta_star=1e12, delta=delta, max_trace_ratio=1e6)
    state = _fit(module, z, y, w)
    _, _, betas = _numpy_rls_dff(z, y, w, beta0, 1e12, delta, np.inf)
    assert np.all(betas == beta0)  # the innovations are large enough to saturate tanh
    decay = beta0 ** np.arange(n - 1, -1, -1.0)
    info = (decay[:, None] * z).T @ z + beta0**n * np.eye(d) / delta  # prior forgotten too
    expected = np.linalg.solve(info, (decay[:, None] * z).T @ y).T
    np.testing.assert_allclose(state.H[0].numpy(), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.P[0].numpy(), np.linalg.inv(info), rtol=1e-9, atol=1e-12)


def test_dynamic_forgetting_matches_transcription_and_weighted_closed_form():
    n, l, p, d, beta0, beta_star, delta = 70, 3, 2, 4, 0.8, 0.7, 20.0
    z, y, w = _problem(2, n=n, l=l, p=p, d=d)
    module = RLSDFF(l, d, p, beta0=beta0, beta_star=beta_star, delta=delta, max_trace_ratio=1e6)
    state = _fit(module, z, y, w)
    h, cov, betas = _numpy_rls_dff(z, y, w, beta0, beta_star, delta, 1e6 * d * delta)
    np.testing.assert_allclose(state.H.numpy(), h, rtol=0, atol=1e-10)
    np.testing.assert_allclose(state.P.numpy(), cov, rtol=1e-10, atol=1e-12)
    assert betas.min() < 0.95  # forgetting was really active
    for j in range(l):  # RLS = argmin of sum_i (prod_{k>i} beta_k) w_i |y_i - H z_i|^2 + prior
        later = np.append(np.cumprod(betas[::-1, j])[::-1][1:], 1.0)
        info = (later * w[:, j])[:, None] * z
        info = info.T @ z + np.prod(betas[:, j]) * np.eye(d) / delta
        rhs = ((later * w[:, j])[:, None] * z).T @ y
        np.testing.assert_allclose(state.H[j].numpy(), np.linalg.solve(info, rhs).T, atol=1e-8)


def test_trace_bound_prevents_wind_up_where_nothing_excites():
    rng = np.random.default_rng(3)
    n, d = 5000, 3
    z = rng.standard_normal((n, d))
    z[:, 2] = 0.0  # a regressor direction that is never excited
    y = z[:, :1] * 2.0 + 0.5 * rng.standard_normal((n, 1))
    w = np.ones((n, 1))
    kwargs = {"beta0": 0.9, "beta_star": 10.0, "delta": 100.0}
    unbounded = _fit(RLSDFF(1, d, 1, max_trace_ratio=1e300, **kwargs), z, y, w)
    bounded = _fit(RLSDFF(1, d, 1, **kwargs), z, y, w)
    assert not bool(torch.isfinite(unbounded.P).all()) or float(unbounded.P[0, 2, 2]) > 1e100
    assert float(torch.trace(bounded.P[0])) <= 100.0 * d * (1 + 1e-12)
    assert abs(float(bounded.H[0, 0, 0]) - 2.0) < 0.5


def test_inactive_rule_keeps_its_estimate_and_covariance():
    z, y, w = _problem(4, n=50, l=2, p=2, d=3)
    module = RLSDFF(2, 3, 2, beta0=0.7, beta_star=5.0, delta=10.0)
    first = _fit(module, z, y, w)
    later_w = w.copy()
    later_w[:, 1] = 0.0
    second = module.fit(*(torch.from_numpy(a) for a in (z, y, later_w)), state=first)
    torch.testing.assert_close(second.H[1], first.H[1], rtol=0, atol=0)
    torch.testing.assert_close(second.P[1], first.P[1], rtol=0, atol=0)


def test_million_step_stream_stays_finite_symmetric_and_bounded():
    n, l, p, d = 1_000_000, 2, 2, 4
    gen = torch.Generator().manual_seed(5)
    z = torch.randn(n, d, generator=gen, dtype=F64)
    z[:, 3] = 0.0
    z[n // 2 :, 0] *= 1e-3  # excitation collapses half way
    truth = torch.tensor([[1.0, -2.0, 0.5, 0.0], [0.0, 1.0, 1.0, 0.0]], dtype=F64)
    y = z @ truth.T + 0.3 * torch.randn(n, p, generator=gen, dtype=F64)
    y[::1000] += 50.0  # outliers drive beta down to beta0
    w = torch.rand(n, l, generator=gen, dtype=F64)
    w[: n // 2, 1] = 0.0  # rule 1 silent for the first half
    module = RLSDFF(l, d, p, beta0=0.95, beta_star=1.0, delta=100.0)
    with torch.inference_mode():
        state = module.fit(z, y, w)
    assert bool(torch.isfinite(state.H).all()) and bool(torch.isfinite(state.P).all())
    assert bool((state.P == state.P.transpose(-1, -2)).all())
    eig = torch.linalg.eigvalsh(state.P)
    assert bool((eig > 0).all())
    assert float(eig.max()) <= 100.0 * d * (1 + 1e-9)
    # the well-excited coefficients are still estimated
    assert float((state.H[:, :, 1:3] - truth[:, 1:3]).abs().max()) < 0.2


def test_gradients_match_finite_differences():
    z, y, w = (torch.from_numpy(a) for a in _problem(6, n=12, l=2, p=2, d=3))
    module = RLSDFF(2, 3, 2, beta0=0.85, beta_star=0.5, delta=5.0)
    gen = torch.Generator().manual_seed(0)
    rh, rp = (
        torch.randn(2, 2, 3, generator=gen, dtype=F64),
        torch.randn(2, 3, 3, generator=gen, dtype=F64),
    )

    def loss() -> torch.Tensor:
        state = module.fit(z, y, w)
        return (state.H * rh).sum() + (state.P * rp).sum()

    params = [module.raw_beta0, module.raw_beta_star, module.raw_delta]
    grads = torch.autograd.grad(loss(), params)
    step = 1e-6
    for param, grad in zip(params, grads, strict=True):
        with torch.no_grad():
            param += step
            up = float(loss())
            param -= 2 * step
            down = float(loss())
            param += step
        assert float(grad) == pytest.approx((up - down) / (2 * step), rel=1e-6, abs=1e-8)
        assert float(grad) != 0.0


def test_state_dict_round_trip_and_continuation():
    z, y, w = (torch.from_numpy(a) for a in _problem(7, n=40, l=2, p=3, d=4))
    module = RLSDFF(2, 4, 3, beta0=0.93, beta_star=2.0, delta=30.0)
    whole = module.fit(z, y, w)
    resumed = module.fit(z[20:], y[20:], w[20:], state=module.fit(z[:20], y[:20], w[:20]))
    torch.testing.assert_close(resumed.H, whole.H, rtol=0, atol=0)
    module.store_state(whole)
    loaded = RLSDFF(2, 4, 3)
    loaded.load_state_dict(module.state_dict())
    for name in ("beta0", "beta_star", "delta"):
        assert float(getattr(loaded, name).detach()) == float(getattr(module, name).detach())
    torch.testing.assert_close(loaded.stored_state().H, whole.H, rtol=0, atol=0)
    torch.testing.assert_close(loaded.stored_state().P, whole.P, rtol=0, atol=0)
    expected = torch.einsum("jpd,nd->njp", whole.H, z)
    torch.testing.assert_close(loaded.predict(z), expected, rtol=1e-12, atol=1e-12)


def test_step_equals_fit_of_one_sample_and_boundaries_are_exact():
    z, y, w = (torch.from_numpy(a) for a in _problem(8, n=5, l=2, p=2, d=3))
    module = RLSDFF(2, 3, 2, beta0=1.0, beta_star=0.0)
    assert float(module.beta0.detach()) == 1.0 and float(module.beta_star.detach()) == 0.0
    state = module.init_state()
    for i in range(5):
        state = module.step(state, z[i], y[i], w[i])
    torch.testing.assert_close(state.H, module.fit(z, y, w).H, rtol=0, atol=0)
    grads = torch.autograd.grad(state.H.sum(), [module.raw_beta0, module.raw_beta_star])
    assert all(float(g) == 0.0 for g in grads)  # closed ends of the domains stay fixed


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(1, 12),
    l=st.integers(1, 4),
    p=st.integers(1, 4),
    d=st.integers(1, 7),
    dtype=st.sampled_from([torch.float32, torch.float64]),
    seed=st.integers(0, 2**31 - 1),
)
def test_fit_matches_transcription_over_shapes(n, l, p, d, dtype, seed):
    z, y, w = _problem(seed, n=n, l=l, p=p, d=d)
    module = RLSDFF(l, d, p, beta0=0.9, beta_star=0.3, delta=3.0, dtype=dtype)
    with torch.no_grad():
        state = module.fit(*(torch.from_numpy(a).to(dtype) for a in (z, y, w)))
    assert state.H.shape == (l, p, d) and state.P.shape == (l, d, d) and state.H.dtype == dtype
    h, cov, _ = _numpy_rls_dff(z, y, w, 0.9, 0.3, 3.0, 3.0 * d)
    tol = 1e-9 if dtype == F64 else 2e-3
    np.testing.assert_allclose(state.H.double().numpy(), h, rtol=tol, atol=tol)
    np.testing.assert_allclose(state.P.double().numpy(), cov, rtol=tol, atol=tol)
    assert bool((state.P == state.P.transpose(-1, -2)).all())


@pytest.mark.parametrize(
    ("z", "y", "w", "match"),
    [
        (torch.zeros(5, 4), torch.zeros(5, 2), torch.zeros(5, 2), r"Z must have shape \(5, 3\)"),
        (torch.zeros(5, 3), torch.zeros(4, 2), torch.zeros(5, 2), r"y must have shape \(5, 2\)"),
        (torch.zeros(5, 3), torch.zeros(5, 2), torch.zeros(5, 3), r"weights must have shape"),
        (torch.full((5, 3), float("nan")), torch.zeros(5, 2), torch.zeros(5, 2), "NaN or inf"),
        (torch.zeros(5, 3), torch.zeros(5, 2), torch.full((5, 2), 1.5), r"in \[0, 1\]"),
        (torch.zeros(5, 3), torch.zeros(5, 2, dtype=F64), torch.zeros(5, 2), "dtype"),
        (torch.zeros(3), torch.zeros(5, 2), torch.zeros(5, 2), r"shape \(N, 3\)"),
    ],
)
def test_fit_rejects_bad_input(z, y, w, match):
    module = RLSDFF(2, 3, 2, dtype=torch.float32)
    with pytest.raises(ValueError, match=match):
        module.fit(z, y, w)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"beta0": 0.0}, r"beta0 must be in \(0, 1\]"),
        ({"beta0": 1.2}, r"beta0 must be in \(0, 1\]"),
        ({"beta_star": -1.0}, "beta_star"),
        ({"delta": 0.0}, "delta"),
        ({"max_trace_ratio": float("inf")}, "max_trace_ratio"),
    ],
)
def test_constructor_rejects_bad_hyperparameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RLSDFF(2, 3, 2, **kwargs)


def test_global_variant_regressor_split_and_batch_least_squares():
    z, y, w = _problem(9, n=60, l=3, p=2, d=4)
    w = w / np.maximum(w.sum(1, keepdims=True), 1e-12)
    phi = global_regressor(torch.from_numpy(z), torch.from_numpy(w))
    h_rules = torch.randn(3, 2, 4, generator=torch.Generator().manual_seed(1), dtype=F64)
    blended = torch.einsum("nj,jpd,nd->np", torch.from_numpy(w), h_rules, torch.from_numpy(z))
    flat = h_rules.transpose(0, 1).reshape(2, 12)  # [H^1, H^2, H^3] side by side
    torch.testing.assert_close(phi @ flat.T, blended, rtol=1e-13, atol=1e-13)
    torch.testing.assert_close(split_global(flat.unsqueeze(0), 3), h_rules, rtol=0, atol=0)
    module = RLSDFF(1, 12, 2, beta_star=0.0, delta=100.0)
    with torch.no_grad():
        state = module.fit(phi, torch.from_numpy(y), torch.ones(60, 1, dtype=F64))
    a = np.concatenate([phi.numpy(), np.eye(12) / 10.0])
    expected = np.linalg.lstsq(a, np.concatenate([y, np.zeros((12, 2))]), rcond=None)[0].T
    np.testing.assert_allclose(
        split_global(state.H, 3).numpy(),
        split_global(torch.from_numpy(expected), 3).numpy(),
        atol=1e-8,
    )
    with pytest.raises(ValueError, match="same batch shape"):
        global_regressor(torch.zeros(5, 4), torch.zeros(4, 3))
    with pytest.raises(ValueError, match=r"\(1, p, l \* D\)"):
        split_global(torch.zeros(2, 2, 12), 3)


def test_step_rejects_bad_shapes():
    module = RLSDFF(2, 3, 2)
    state = module.init_state()
    ok = (torch.zeros(3, dtype=F64), torch.zeros(2, dtype=F64), torch.zeros(2, dtype=F64))
    with pytest.raises(ValueError, match=r"Z must be a tensor of shape \(3,\)"):
        module.step(state, torch.zeros(1, 3, dtype=F64), *ok[1:])
    with pytest.raises(ValueError, match=r"weights must be a tensor of shape \(2,\)"):
        module.step(state, *ok[:2], torch.zeros(3, dtype=F64))
    with pytest.raises(ValueError, match=r"state.P must have shape \(2, 3, 3\)"):
        module.step(RLSState(state.H, state.P[:, :2]), *ok)


def _ridge_reference(h0, p0, zs, ys, ws):
    """Weighted ridge regression in 40-digit arithmetic: ``P = (P0^-1 + Z^T W Z)^-1``,
    ``H^T = P (P0^-1 H0^T + Z^T W Y)`` per rule (mpmath), as float64 arrays."""
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 40
    out_h, out_p = [], []
    for j in range(ws.shape[1]):
        z, y, w = (mpmath.matrix(a.tolist()) for a in (zs, ys, ws[:, j : j + 1]))
        info = mpmath.matrix(p0[j].tolist()) ** -1
        rhs = info * mpmath.matrix(h0[j].T.tolist())
        for t in range(z.rows):
            row = z[t, :]
            info += w[t] * row.T * row
            rhs += w[t] * row.T * y[t, :]
        cov = info**-1
        out_h.append(np.array((cov * rhs).T.tolist(), dtype=float))
        out_p.append(np.array(cov.tolist(), dtype=float))
    return np.stack(out_h), np.stack(out_p)


def test_least_squares_form_equals_the_recursion_and_a_40_digit_reference():
    """beta* = 0: the fit loop's QR form of weighted ridge regression against the eq 12-13
    recursion (taken when beta* needs a gradient) and 40-digit arithmetic; it resumes from a
    fitted state, keeps an idle rule's state bit for bit, and its P is exactly symmetric."""
    from torch_it2pf.optim._rls_core import rls_dff_fit_loop, weighted_least_squares

    generator = torch.Generator().manual_seed(4)
    n, rules, width, outputs = 300, 3, 7, 2
    zs = torch.randn(n, width, generator=generator, dtype=F64) * torch.logspace(-2, 1, width)
    ys = zs[:, :2] @ torch.tensor([[1.0, -2.0], [0.5, 3.0]], dtype=F64)
    ys = ys + 0.1 * torch.randn(n, outputs, generator=generator, dtype=F64)
    ws = torch.rand(n, rules, generator=generator, dtype=F64)
    ws[:, 2] = 0.0  # an idle rule
    h = 0.1 * torch.randn(rules, outputs, width, generator=generator, dtype=F64)
    p = 100.0 * torch.eye(width, dtype=F64).expand(rules, -1, -1).contiguous()
    beta0, inv_trace = torch.tensor(0.99, dtype=F64), torch.tensor(1.0 / (100 * width), dtype=F64)
    zero = torch.zeros((), dtype=F64)
    with torch.no_grad():
        first = rls_dff_fit_loop(h, p, zs[:100], ys[:100], ws[:100], beta0, zero, inv_trace)
        fast = rls_dff_fit_loop(*first, zs[100:], ys[100:], ws[100:], beta0, zero, inv_trace)
        recursion = rls_dff_fit_loop(
            h, p, zs, ys, ws, beta0, zero.clone().requires_grad_(), inv_trace
        )
        blocked = weighted_least_squares(h, p, zs, ys, ws, block=7)
    ref_h, ref_p = _ridge_reference(h.numpy(), p.numpy(), zs.numpy(), ys.numpy(), ws.numpy())
    for got_h, got_p in (fast, blocked, recursion):  # errors here: 1e-15..3e-14 (P up to 100)
        np.testing.assert_allclose(got_h.numpy(), ref_h, rtol=0, atol=1e-13)
        np.testing.assert_allclose(got_p.numpy(), ref_p, rtol=0, atol=1e-12)
    assert torch.equal(fast[0][2], h[2]) and torch.equal(fast[1][2], p[2])
    assert torch.equal(fast[1], fast[1].transpose(1, 2))
    module = RLSDFF(rules, width, outputs, beta_star=0.0, delta=100.0, least_squares=False)
    with torch.no_grad():
        plain = module.fit(zs, ys, ws, state=RLSState(h, p))
    assert torch.equal(plain.H, recursion[0]) and torch.equal(plain.P, recursion[1])


def test_log_evidence_equals_the_profiled_gaussian_marginal_likelihood():
    """The eigenbasis formula of optim/evidence.py against the N-dimensional Gaussian: with unit
    weights, ``log N(y_k | 0, s_k^2 (I + delta Z Z^T))`` at each output's best ``s_k^2``, summed
    over outputs (torch.distributions), up to one constant; with grades, the same N x N
    matrices of the whitened data."""
    from torch_it2pf.optim.evidence import evidence_prior_scale, log_evidence

    gen = torch.Generator().manual_seed(8)
    n, width, outputs = 30, 4, 2
    zs = torch.randn(n, width, generator=gen, dtype=F64)
    ys = zs @ torch.randn(width, outputs, generator=gen, dtype=F64) * 0.3
    ys = ys + 0.5 * torch.randn(n, outputs, generator=gen, dtype=F64)
    ws = torch.cat([torch.ones(n, 1, dtype=F64), torch.rand(n, 1, generator=gen, dtype=F64)], 1)
    deltas = torch.logspace(-3, 2, 11, dtype=F64)
    got = log_evidence(zs, ys, ws, deltas)  # (2, 11)
    for rule in range(2):
        root = ws[:, rule].sqrt().unsqueeze(-1)
        z, y, count = root * zs, root * ys, float(ws[:, rule].sum())
        direct = []
        for delta in deltas:
            cov = torch.eye(n, dtype=F64) + delta * z @ z.T
            quad = (y * torch.linalg.solve(cov, y)).sum(0)  # (p,)
            direct.append(-0.5 * count * quad.log().sum() - 0.5 * outputs * torch.logdet(cov))
            if rule == 0:  # unit weights: the profiled likelihood itself
                best = [
                    torch.distributions.MultivariateNormal(
                        torch.zeros(n, dtype=F64), q / n * cov
                    ).log_prob(y[:, k])
                    for k, q in enumerate(quad)
                ]
                const = -0.5 * n * outputs * (math.log(2 * math.pi / n) + 1.0)
                assert float(sum(best)) == pytest.approx(float(direct[-1]) + const, abs=1e-9)
        torch.testing.assert_close(got[rule], torch.stack(direct), rtol=0, atol=1e-9)
    # pure noise chooses the grid's smallest scale (1e3 * 1e-4), a clean linear law a large one
    noise = torch.randn(n, outputs, generator=gen, dtype=F64)
    clean = zs @ torch.randn(width, outputs, generator=gen, dtype=F64)
    clean = clean + 1e-3 * torch.randn(n, outputs, generator=gen, dtype=F64)
    ones = torch.ones(n, 1, dtype=F64)
    assert float(evidence_prior_scale(zs, noise, ones, 1e3)) == pytest.approx(0.1)
    assert float(evidence_prior_scale(zs, clean, ones, 1e3)) > 1.0
