"""Tests of the UKF, RTS smoother and derivative estimators against independent references."""

import math

import numpy as np
import pytest
import torch

from torch_it2pf.filtering import (
    DerivativeFilter,
    LinearMap,
    MerweSigmaPoints,
    UnscentedKalmanFilter,
    constant_acceleration_model,
    estimate_derivatives,
    unscented_transform,
)
from torch_it2pf.models.kinematics import episode_bounds, kinematics

F64 = torch.float64


def _spd(rng: np.random.Generator, k: int, scale: float) -> np.ndarray:
    a = rng.standard_normal((k, k))
    return scale * (a @ a.T / k + 0.5 * np.eye(k))


def _linear_system(seed: int, s: int = 4, m: int = 2, batch: int = 3, steps: int = 30):
    rng = np.random.default_rng(seed)
    f = np.linalg.qr(rng.standard_normal((s, s)))[0] * 0.95 + 0.05 * rng.standard_normal((s, s))
    h = rng.standard_normal((m, s))
    q, r = _spd(rng, s, 0.1), _spd(rng, m, 0.5)
    mean0 = rng.standard_normal((batch, s))
    cov0 = np.stack([_spd(rng, s, 1.0) for _ in range(batch)])
    zs = rng.standard_normal((batch, steps, m)) * 2.0
    return f, h, q, r, mean0, cov0, zs


def _numpy_kalman(f, h, q, r, mean0, cov0, zs):
    means, covs = np.zeros(zs.shape[:2] + (f.shape[0],)), np.zeros(zs.shape[:2] + f.shape)
    for b in range(zs.shape[0]):
        m, p = mean0[b], cov0[b]
        for t in range(zs.shape[1]):
            if t > 0:
                m, p = f @ m, f @ p @ f.T + q
            s = h @ p @ h.T + r
            k = p @ h.T @ np.linalg.inv(s)
            m, p = m + k @ (zs[b, t] - h @ m), p - k @ s @ k.T
            means[b, t], covs[b, t] = m, p
    return means, covs


def _numpy_rts(f, q, means, covs):
    sm, sp = means.copy(), covs.copy()
    for b in range(means.shape[0]):
        for t in range(means.shape[1] - 2, -1, -1):
            pred_m, pred_p = f @ means[b, t], f @ covs[b, t] @ f.T + q
            g = covs[b, t] @ f.T @ np.linalg.inv(pred_p)
            sm[b, t] = means[b, t] + g @ (sm[b, t + 1] - pred_m)
            sp[b, t] = covs[b, t] + g @ (sp[b, t + 1] - pred_p) @ g.T
    return sm, sp


def _ukf(f, h, q, r, **kwargs):
    t = torch.from_numpy
    return UnscentedKalmanFilter(LinearMap(t(f)), LinearMap(t(h)), t(q), t(r), **kwargs)


@pytest.mark.parametrize(("alpha", "kappa"), [(1.0, 0.0), (0.5, 1.0), (0.1, 0.0)])
def test_ukf_equals_kalman_filter_and_rts_on_linear_system(alpha, kappa):
    f, h, q, r, mean0, cov0, zs = _linear_system(seed=int(10 * alpha))
    ukf = _ukf(f, h, q, r, alpha=alpha, kappa=kappa)
    means, covs = ukf.filter(torch.from_numpy(zs), torch.from_numpy(mean0), torch.from_numpy(cov0))
    ref_means, ref_covs = _numpy_kalman(f, h, q, r, mean0, cov0, zs)
    np.testing.assert_allclose(means.numpy(), ref_means, rtol=0, atol=1e-10)
    np.testing.assert_allclose(covs.numpy(), ref_covs, rtol=0, atol=1e-10)
    s_means, s_covs = ukf.smooth(means, covs)
    ref_s_means, ref_s_covs = _numpy_rts(f, q, ref_means, ref_covs)
    np.testing.assert_allclose(s_means.numpy(), ref_s_means, rtol=0, atol=1e-10)
    np.testing.assert_allclose(s_covs.numpy(), ref_s_covs, rtol=0, atol=1e-10)
    # smoothing shrinks the uncertainty except at the last sample, where it is the filter's
    assert bool(
        (s_covs.diagonal(dim1=-2, dim2=-1) <= covs.diagonal(dim1=-2, dim2=-1) + 1e-12).all()
    )
    torch.testing.assert_close(s_means[:, -1], means[:, -1], rtol=0, atol=0)


def test_ukf_step_predict_update_compose():
    f, h, q, r, mean0, cov0, zs = _linear_system(seed=3, steps=3)
    ukf = _ukf(f, h, q, r, alpha=0.5)
    m, p = torch.from_numpy(mean0), torch.from_numpy(cov0)
    z = torch.from_numpy(zs)
    means, covs = ukf.filter(z, m, p)
    m1, p1 = ukf.update(m, p, z[:, 0])
    m2, p2 = ukf.step(m1, p1, z[:, 1])
    torch.testing.assert_close(m2, means[:, 1], rtol=0, atol=1e-13)
    torch.testing.assert_close(p2, covs[:, 1], rtol=0, atol=1e-13)
    pm, pp = ukf.predict(m1, p1)
    torch.testing.assert_close(pm, m1 @ torch.from_numpy(f).T, rtol=0, atol=1e-13)
    assert bool((p2 == p2.transpose(-1, -2)).all())


def _fx(x):
    return torch.stack([x[..., 0] + 0.1 * x[..., 1], x[..., 1] - 0.1 * torch.sin(x[..., 0])], -1)


def _hx(x):
    return torch.stack(
        [torch.sqrt(1.0 + x[..., 0] ** 2 + x[..., 1] ** 2), x[..., 0] * x[..., 1]], -1
    )


def _numpy_ukf(fx, hx, q, r, mean0, cov0, zs, alpha, beta, kappa):
    """Textbook UKF (Wan & van der Merwe), one sigma point at a time."""
    s = len(mean0)
    lam = alpha**2 * (s + kappa) - s
    wm = np.full(2 * s + 1, 0.5 / (s + lam))
    wc = wm.copy()
    wm[0] = lam / (s + lam)
    wc[0] = wm[0] + 1 - alpha**2 + beta

    def points(m, p):
        root = np.linalg.cholesky((s + lam) * p)
        return [m] + [m + root[:, i] for i in range(s)] + [m - root[:, i] for i in range(s)]

    m, p, out = mean0, cov0, []
    for t, z in enumerate(zs):
        if t > 0:
            ys = [fx(x) for x in points(m, p)]
            mp = sum(w * y for w, y in zip(wm, ys, strict=True))
            p = sum(w * np.outer(y - mp, y - mp) for w, y in zip(wc, ys, strict=True)) + q
            m = mp
        xs = points(m, p)
        hs = [hx(x) for x in xs]
        zh = sum(w * y for w, y in zip(wm, hs, strict=True))
        pzz = sum(w * np.outer(y - zh, y - zh) for w, y in zip(wc, hs, strict=True)) + r
        pxz = sum(w * np.outer(x - m, y - zh) for w, x, y in zip(wc, xs, hs, strict=True))
        k = pxz @ np.linalg.inv(pzz)
        m, p = m + k @ (z - zh), p - k @ pzz @ k.T
        out.append(m)
    return np.array(out)


def test_ukf_nonlinear_matches_textbook_transcription():
    rng = np.random.default_rng(7)
    q, r = _spd(rng, 2, 0.01), _spd(rng, 2, 0.1)
    mean0, cov0 = np.array([0.5, -0.2]), _spd(rng, 2, 0.3)
    zs = rng.standard_normal((15, 2)) * 0.3 + np.array([1.2, 0.0])

    def np_fx(x):
        return np.array([x[0] + 0.1 * x[1], x[1] - 0.1 * np.sin(x[0])])

    def np_hx(x):
        return np.array([np.sqrt(1 + x[0] ** 2 + x[1] ** 2), x[0] * x[1]])

    ukf = UnscentedKalmanFilter(
        _fx, _hx, torch.from_numpy(q), torch.from_numpy(r), alpha=0.7, beta=2.0, kappa=1.0
    )
    means, _ = ukf.filter(torch.from_numpy(zs), torch.from_numpy(mean0), torch.from_numpy(cov0))
    expected = _numpy_ukf(np_fx, np_hx, q, r, mean0, cov0, zs, 0.7, 2.0, 1.0)
    np.testing.assert_allclose(means.numpy(), expected, rtol=0, atol=1e-10)


@pytest.mark.parametrize("alpha", [1e-3, 0.3, 1.0])
def test_unscented_transform_exact_mean_of_quadratic(alpha):
    """E[x^T A x] = mu^T A mu + tr(A P): the UT mean is exact for quadratics, for any alpha."""
    rng = np.random.default_rng(11)
    a, mu, p = rng.standard_normal((3, 3)), rng.standard_normal(3), _spd(rng, 3, 1.0)
    sigma = MerweSigmaPoints(3, alpha=alpha)
    pts = sigma.points(torch.from_numpy(mu), torch.from_numpy(p))
    wm, wc = sigma.weights(F64, pts.device)
    values = torch.einsum("si,ij,sj->s", pts, torch.from_numpy(a), pts).unsqueeze(-1)
    mean, _, _ = unscented_transform(values, wm, wc)
    expected = mu @ a @ mu + np.trace(a @ p)
    np.testing.assert_allclose(float(mean), expected, rtol=1e-9 / alpha)
    # and mean and covariance of the points themselves are recovered
    m, c, _ = unscented_transform(pts, wm, wc)
    np.testing.assert_allclose(m.numpy(), mu, atol=1e-9)
    np.testing.assert_allclose(c.numpy(), p, atol=1e-8 if alpha < 0.01 else 1e-12)


# ---------------------------------------------------------------- derivatives


def test_constant_acceleration_model_matrices():
    dt, q, r = 0.02, 3.0, 0.1
    model = constant_acceleration_model(dt, 2, process_noise=q, measurement_noise=r)
    block = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
    g = np.array([dt**3 / 6, dt**2 / 2, dt])
    np.testing.assert_allclose(model.transition[3:, 3:].numpy(), block, rtol=1e-15)
    np.testing.assert_allclose(model.transition[:3, 3:].numpy(), 0.0)
    np.testing.assert_allclose(
        model.process_noise[:3, :3].numpy(), q**2 * np.outer(g, g), rtol=1e-15
    )
    np.testing.assert_allclose(model.measurement_noise.numpy(), r**2 * np.eye(2))
    np.testing.assert_allclose(model.observation.numpy(), [[1, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0]])
    # the model propagates an exact constant-acceleration trajectory exactly
    state = torch.tensor([1.0, -2.0, 4.0, 0.5, 0.0, -1.0], dtype=F64)
    t = 5 * dt
    for _ in range(5):
        state = model.fx(state)
    exact = [1 - 2 * t + 2 * t**2, -2 + 4 * t, 4.0, 0.5 - 0.5 * t**2, -t, -1.0]
    np.testing.assert_allclose(state.numpy(), exact, rtol=1e-13, atol=1e-15)


FREQS = (0.5, 1.0, 2.0)


def _sinusoids(steps: int = 1000, dt: float = 0.01, seed: int = 0):
    """``sqrt(2) sin(2 pi f t)`` (unit variance) plus N(0, 0.05^2) noise, one row per frequency."""
    t = torch.arange(steps, dtype=F64) * dt
    w = 2 * math.pi * torch.tensor(FREQS, dtype=F64)[:, None]
    noise = 0.05 * torch.randn(steps, generator=torch.Generator().manual_seed(seed), dtype=F64)
    truth = [
        math.sqrt(2) * torch.sin(w * t),
        math.sqrt(2) * w * torch.cos(w * t),
        -math.sqrt(2) * w * w * torch.sin(w * t),
    ]
    return (truth[0] + noise)[..., None], [x[..., None] for x in truth]


# (causal, freq) -> measured RMS errors (position, velocity, acceleration) after a 1 s settling
# time, as in the estimate_derivatives docstring; asserted with a 1.5x margin.
MEASURED_RMS = {
    False: {0.5: (0.014, 0.21, 4.5), 1.0: (0.014, 0.21, 4.8), 2.0: (0.016, 0.30, 13.7)},
    True: {0.5: (0.030, 0.81, 11.2), 1.0: (0.031, 1.01, 20.4), 2.0: (0.081, 4.96, 139.0)},
}


@pytest.fixture(scope="module")
def sinusoid_errors():
    x, truth = _sinusoids()
    errors = {}
    for causal in (False, True):
        estimates = estimate_derivatives(x, 0.01, causal=causal)
        errors[causal] = [
            (e - t)[:, 100:, 0].square().mean(-1).sqrt()
            for e, t in zip(estimates, truth, strict=True)
        ]
    raw_velocity = torch.diff(x, dim=-2) / 0.01
    errors["raw"] = (raw_velocity - truth[1][:, :-1])[:, 100:, 0].square().mean(-1).sqrt()
    return errors


@pytest.mark.parametrize("causal", [False, True])
def test_derivatives_of_noisy_sinusoid_have_bounded_error(sinusoid_errors, causal):
    for i, freq in enumerate(FREQS):
        for k, bound in enumerate(MEASURED_RMS[causal][freq]):
            assert float(sinusoid_errors[causal][k][i]) < 1.5 * bound, (freq, k)


def test_offline_beats_causal_beats_raw_differences(sinusoid_errors):
    offline, causal = sinusoid_errors[False][1], sinusoid_errors[True][1]
    assert bool((offline < causal).all())
    raw = sinusoid_errors["raw"]  # velocity by raw differences: noise * sqrt(2) / dt = 7.1
    assert bool((causal < raw).all())
    assert bool((causal[:2] < raw[:2] / 5).all())  # up to 1 Hz, 7x better than raw differences


def test_causal_mode_uses_no_future_samples():
    x = torch.randn(2, 80, 3, generator=torch.Generator().manual_seed(1), dtype=F64).cumsum(1) * 0.1
    changed = x.clone()
    changed[:, 50:] += 5.0
    past = [e[:, :50] for e in estimate_derivatives(x, 0.01, causal=True)]
    past_changed = [e[:, :50] for e in estimate_derivatives(changed, 0.01, causal=True)]
    for a, b in zip(past, past_changed, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # the offline mode does look ahead
    offline = estimate_derivatives(x, 0.01)[1][:, 45:50]
    offline_changed = estimate_derivatives(changed, 0.01)[1][:, 45:50]
    assert float((offline - offline_changed).abs().max()) > 1.0


def test_episode_starts_restart_the_filter():
    x = torch.randn(60, 2, generator=torch.Generator().manual_seed(2), dtype=F64).cumsum(0) * 0.1
    for causal in (True, False):
        joint = estimate_derivatives(x, 0.01, causal=causal, episode_starts=[25])
        first = estimate_derivatives(x[:25], 0.01, causal=causal)
        second = estimate_derivatives(x[25:], 0.01, causal=causal)
        for j, a, b in zip(joint, first, second, strict=True):
            torch.testing.assert_close(j, torch.cat([a, b]), rtol=0, atol=0)


def test_streaming_filter_equals_batch_causal_and_scripts():
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(4, 200, 3, generator=gen, dtype=F64).cumsum(1) * 0.05
    kwargs = {"process_noise": 300.0, "measurement_noise": 0.02, "initial_std": (1.0, 10.0)}
    batch = estimate_derivatives(x, 0.01, causal=True, **kwargs)
    eager = DerivativeFilter(0.01, **kwargs)
    scripted = torch.jit.script(eager)
    for module in (eager, scripted):
        mean, cov = module.init_state(x[:, 0])
        outs = [(mean[..., 0], mean[..., 1], mean[..., 2])]
        for t in range(1, x.shape[1]):
            position, velocity, acceleration, mean, cov = module.step(x[:, t], mean, cov)
            outs.append((position, velocity, acceleration))
        for k in range(3):
            stream = torch.stack([o[k] for o in outs], dim=1)
            torch.testing.assert_close(stream, batch[k], rtol=1e-10, atol=1e-10)
        for k, whole in enumerate(module.filter(x)):
            torch.testing.assert_close(whole, batch[k], rtol=1e-10, atol=1e-10)
    m0, c0 = eager.init_state(x[:, 0])
    m1, c1 = scripted.init_state(x[:, 0])
    torch.testing.assert_close(scripted(x[:, 1], m1, c1), eager(x[:, 1], m0, c0), rtol=0, atol=0)


def test_model_kinematics_filters_ragged_episodes_as_one_batch():
    """All episodes in one padded batch equal the filter run episode by episode, bit for bit:
    ragged lengths (a long one, several short, a single sample), with a glitch the gate rejects."""
    lengths = [300, 7, 120, 1, 118, 40]
    x = torch.randn(sum(lengths), 3, generator=torch.Generator().manual_seed(5), dtype=F64)
    x = x.cumsum(0) * 0.05
    x[200, 1] = 1e3
    episodes = torch.cat([torch.full((n,), e) for e, n in enumerate(lengths)])
    kwargs = {"process_noise": 300.0, "measurement_noise": 0.02, "gate": 6.0}
    joint = kinematics(x, 0.01, episodes, causal=True, **kwargs)
    filt = DerivativeFilter(0.01, **kwargs)
    bounds = episode_bounds(episodes)
    single = [filt.filter(x[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    for k in range(3):
        torch.testing.assert_close(
            joint[k], torch.cat([part[k] for part in single]), rtol=0, atol=0
        )
    assert float(joint.position[200, 1]) < 10.0  # the glitch was gated in the batch too


@pytest.mark.parametrize(
    ("x", "kwargs", "match"),
    [
        (torch.full((10, 2), float("nan"), dtype=F64), {}, "NaN or inf"),
        (torch.zeros(10, dtype=F64), {}, r"\(\*batch, T, n\)"),
        (torch.zeros(0, 2, dtype=F64), {}, "T, n >= 1"),
        (torch.zeros(10, 2, dtype=F64), {"episode_starts": [5, 3]}, "strictly increasing"),
        (torch.zeros(10, 2, dtype=F64), {"episode_starts": [12]}, "strictly increasing"),
        (torch.zeros(10, 2, dtype=F64), {"episode_starts": [9]}, "at least 2 samples"),
        (torch.zeros(10, 2, dtype=F64), {"measurement_noise": 0.0}, "measurement_noise"),
        (torch.zeros(10, 2, dtype=F64), {"initial_std": (1.0, -1.0)}, "initial_std"),
    ],
)
def test_estimate_derivatives_rejects_bad_input(x, kwargs, match):
    with pytest.raises(ValueError, match=match):
        estimate_derivatives(x, 0.01, **kwargs)


def test_filters_reject_bad_state_shapes():
    ukf = _ukf(*_linear_system(seed=0)[:4])
    with pytest.raises(ValueError, match=r"mean must have shape \(\*batch, 4\)"):
        ukf.predict(torch.zeros(3, dtype=F64), torch.eye(4, dtype=F64))
    with pytest.raises(ValueError, match=r"z must have shape \(\*batch, 2\)"):
        ukf.update(torch.zeros(4, dtype=F64), torch.eye(4, dtype=F64), torch.zeros(3, dtype=F64))
    with pytest.raises(ValueError, match="NaN or inf"):
        ukf.predict(torch.full((4,), float("nan"), dtype=F64), torch.eye(4, dtype=F64))
    with pytest.raises(ValueError, match="not positive definite"):
        ukf.predict(torch.zeros(4, dtype=F64), -torch.eye(4, dtype=F64))
    with pytest.raises(ValueError, match="filter's dtype"):
        ukf.predict(torch.zeros(4), torch.eye(4))
    filt = DerivativeFilter(0.01)
    mean, cov = filt.init_state(torch.zeros(2, 3, dtype=F64))
    with pytest.raises(ValueError, match="mean must have shape"):
        filt.step(torch.zeros(2, 3, dtype=F64), mean[:, :2], cov)
    with pytest.raises(ValueError, match="dtype"):
        filt.step(torch.zeros(2, 3), mean.float(), cov.float())


def test_innovation_gate_keeps_one_glitch_from_poisoning_the_estimates():
    """A 1000-unit spike is rejected by the gate; without it the estimates stay off for long."""
    from torch_it2pf.filtering import DerivativeFilter

    dt = 0.01
    t = torch.arange(600, dtype=torch.float64) * dt
    x = torch.stack([torch.sin(2 * t), torch.cos(3 * t)], -1)
    spiked = x.clone()
    spiked[300, 0] += 1000.0
    gated = DerivativeFilter(dt, process_noise=1000.0, measurement_noise=0.05, gate=100.0)
    open_ = DerivativeFilter(dt, process_noise=1000.0, measurement_noise=0.05)
    clean = gated.filter(x)
    for k in range(3):  # the gate never acts on clean data: identical to the ungated filter
        torch.testing.assert_close(clean[k], open_.filter(x)[k], rtol=0, atol=0)
    with_gate = gated.filter(spiked)[0]
    without = open_.filter(spiked)[0]
    # the rejected sample costs one predict-only step: a deviation of 2e-4 here
    assert float((with_gate - clean[0]).abs().max()) < 1e-3
    assert float((without - clean[0]).abs()[300:].max()) > 100.0
    # a sustained jump is taken once the predicted variance has grown past it
    jumped = x.clone()
    jumped[300:, 0] += 50.0
    after = gated.filter(jumped)[0]
    assert float((after[400:, 0] - jumped[400:, 0]).abs().max()) < 0.1


def test_innovation_gate_must_be_positive():
    from torch_it2pf.filtering import DerivativeFilter

    with pytest.raises(ValueError, match="gate"):
        DerivativeFilter(0.01, gate=0.0)
