"""LMF / UMF of the GP membership against eq 15-19 transcribed in NumPy (not through the library).

eq 6: FCM grade ``w_j(z) = 1 / sum_k (|z - c_j| / |z - c_k|)^(2 / (chi - 1))`` (prior mean, eq 15);
eq 16: ``k(a, b) = s^2 exp(-|a - b|^2 / (2 eta^2))``; eq 17-18: posterior of the grade observed as
``Omega* = w(Z_measured)`` at ``Z*`` with noise ``sigma_eps``; eq 19: ``mean -/+ alpha * std``,
clamped to [0, 1] (eq 20). A bound built from ``alpha * variance`` must fail this test.
"""

import numpy as np
import pytest
import torch

from torch_it2pf.membership import GPMembership

ALPHA, CHI = 1.96, 1.7
OUTPUTSCALE, LENGTHSCALE, NOISE = np.array([0.05, 0.02, 0.08]), np.array([0.6, 0.9, 0.4]), 0.05


def _grades(z, centers, chi):
    distance = np.linalg.norm(z[:, None, :] - centers[None], axis=-1)  # (N, l)
    ratio = (distance[:, :, None] / distance[:, None, :]) ** (2.0 / (chi - 1.0))
    return 1.0 / ratio.sum(-1)


def _kernel(a, b, scale, length):
    sq = ((a[:, None, :] - b[None]) ** 2).sum(-1)
    return scale * np.exp(-0.5 * sq / length**2)


def _reference(query, train_x, observed_x, centers):
    """``(mean, std)`` each ``(B, l)`` from eq 15-18."""
    prior_q, prior_t = _grades(query, centers, CHI), _grades(train_x, centers, CHI)
    omega = _grades(observed_x, centers, CHI)
    mean, std = np.empty_like(prior_q), np.empty_like(prior_q)
    for j in range(centers.shape[0]):
        gram = _kernel(train_x, train_x, OUTPUTSCALE[j], LENGTHSCALE[j])
        gram += NOISE**2 * np.eye(len(train_x))
        cross = _kernel(query, train_x, OUTPUTSCALE[j], LENGTHSCALE[j])
        mean[:, j] = prior_q[:, j] + cross @ np.linalg.solve(gram, omega[:, j] - prior_t[:, j])
        variance = OUTPUTSCALE[j] - np.einsum("bm,bm->b", cross, np.linalg.solve(gram, cross.T).T)
        std[:, j] = np.sqrt(np.maximum(variance, 0.0))
    return mean, std


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(19)
    centers = np.array([[-1.0, 0.2], [0.8, -0.6], [0.3, 1.1]])
    train_x = rng.normal(size=(40, 2))
    observed_x = train_x + 0.15 * rng.normal(size=train_x.shape)
    membership = GPMembership(torch.tensor(centers), CHI, alpha=ALPHA, noise_std=NOISE)
    with torch.no_grad():
        membership.raw_outputscale.copy_(torch.log(torch.expm1(torch.tensor(OUTPUTSCALE))))
        membership.raw_lengthscale.copy_(torch.log(torch.expm1(torch.tensor(LENGTHSCALE))))
    membership.fit(
        torch.tensor(train_x),
        torch.tensor(observed_x),
        n_observations=40,
        learn_hyperparameters=False,
    )
    query = np.concatenate([rng.normal(size=(300, 2)), 3.0 * rng.normal(size=(100, 2))])
    return membership, centers, train_x, observed_x, query


def test_lmf_umf_equal_eq_19_with_alpha_times_std(fitted):
    membership, centers, train_x, observed_x, query = fitted
    with torch.no_grad():
        lower, upper = membership(torch.tensor(query))
    mean, std = _reference(query, train_x, observed_x, centers)
    expected_lower = np.clip(mean - ALPHA * std, 0.0, 1.0)
    expected_upper = np.clip(mean + ALPHA * std, 0.0, 1.0)
    np.testing.assert_allclose(lower.numpy(), expected_lower, rtol=0, atol=1e-10)
    np.testing.assert_allclose(upper.numpy(), expected_upper, rtol=0, atol=1e-10)
    # the test has teeth: the bounds are mostly unclamped, and alpha * variance is far off there
    inside = (expected_lower > 0) & (expected_upper < 1)
    assert inside.sum() > 300  # of 1200 bounds
    mutant = np.clip(mean + ALPHA * std**2, 0.0, 1.0)
    assert np.abs(mutant - expected_upper)[inside].max() > 1e-3


def test_band_is_widest_away_from_the_observations(fitted):
    membership, centers, train_x, observed_x, query = fitted
    with torch.no_grad():
        lower, upper = membership(torch.tensor(query))
    width = (upper - lower).numpy()
    near, far = width[:300].mean(), width[300:].mean()
    assert far > 1.5 * near  # the posterior std grows out of distribution
