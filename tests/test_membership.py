"""GP membership functions (eq 15-20) against GPyTorch and a direct NumPy evaluation of eq 18."""

import gpytorch
import numpy as np
import pytest
import torch

from torch_it2pf.clustering import fcm_membership
from torch_it2pf.membership import GPMembership
from torch_it2pf.membership._gpytorch_model import MembershipExactGP


def _blobs(seed: int, n_per: int = 60):
    gen = torch.Generator().manual_seed(seed)
    centers = torch.tensor([[-1.5, 0.0], [1.5, 0.5], [0.0, 1.8]], dtype=torch.float64)
    clean = torch.cat([c + 0.4 * torch.randn(n_per, 2, generator=gen, dtype=torch.float64)
                       for c in centers])
    measured = clean + 0.15 * torch.randn(clean.shape, generator=gen, dtype=torch.float64)
    return centers, clean, measured


def _fitted(seed: int = 0, **kwargs) -> GPMembership:
    centers, clean, measured = _blobs(seed)
    gp = GPMembership(centers, chi=2.0, **kwargs)
    return gp.fit(clean, measured, n_observations=80, seed=seed, n_iter=60)


def test_posterior_matches_direct_eq18():
    gp = _fitted()
    query = torch.randn(50, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        mean, std = gp.posterior(query)
        chi = float(gp.chi)
        outputscale, lengthscale, noise_std = gp.outputscale, gp.lengthscale, gp.noise_std
        train_y = gp.train_y
    zs = gp.train_x.numpy()
    q = query.numpy()
    centers = gp.centers.numpy()

    def grade(points):
        d = ((points[:, None, :] - centers[None]) ** 2).sum(-1) ** 0.5
        ratio = (d[:, :, None] / d[:, None, :]) ** (2.0 / (chi - 1.0))
        return 1.0 / ratio.sum(-1)

    for j in range(3):
        s2 = float(outputscale[j])
        ell = float(lengthscale[j])
        noise = float(noise_std[j]) ** 2

        def k(a, b, s2=s2, ell=ell):
            return s2 * np.exp(-((a[:, None, :] - b[None]) ** 2).sum(-1) / (2 * ell**2))

        gram = k(zs, zs) + noise * np.eye(len(zs))
        k_star = k(zs, q)
        residual = train_y[j].numpy() - grade(zs)[:, j]
        mean_ref = grade(q)[:, j] + k_star.T @ np.linalg.solve(gram, residual)
        var_ref = s2 - np.einsum("ij,ij->j", k_star, np.linalg.solve(gram, k_star))
        np.testing.assert_allclose(mean[:, j].numpy(), mean_ref, atol=1e-9)
        np.testing.assert_allclose(std[:, j].numpy(), np.sqrt(np.maximum(var_ref, 0)), atol=1e-7)


def test_posterior_matches_gpytorch():
    gp = _fitted(seed=1)
    l = gp.n_rules
    likelihood = gpytorch.likelihoods.GaussianLikelihood(batch_shape=torch.Size([l]))
    train_x = gp.train_x.unsqueeze(0).expand(l, -1, -1)
    with torch.no_grad():
        train_y = gp.train_y
    model = MembershipExactGP(train_x, train_y, gp.centers, float(gp.chi.detach()), likelihood)
    model = model.double()
    model.covar_module.outputscale = gp.outputscale.detach()
    model.covar_module.base_kernel.lengthscale = gp.lengthscale.detach().reshape(l, 1, 1)
    likelihood.noise = gp.noise_std.detach().pow(2).reshape(l, 1)
    model.eval()
    query = torch.randn(40, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(4))
    with torch.no_grad(), gpytorch.settings.fast_computations(False, False, False):
        out = model(query.unsqueeze(0).expand(l, -1, -1))
    with torch.no_grad():
        mean, std = gp.posterior(query)
    torch.testing.assert_close(mean, out.mean.T, atol=1e-6, rtol=0)
    torch.testing.assert_close(std, out.variance.clamp_min(0).sqrt().T, atol=1e-6, rtol=0)


def test_bounds_are_ordered_and_clamped():
    gp = _fitted(seed=2)
    query = 4.0 * torch.randn(2000, 2, dtype=torch.float64,
                              generator=torch.Generator().manual_seed(5))
    lower, upper = gp(query)
    assert bool((lower >= 0).all()) and bool((upper <= 1).all()) and bool((lower <= upper).all())
    # The footprint widens away from the data: far queries have a wider interval than near ones.
    near = (lower - upper).abs()[query.norm(dim=-1) < 1.5].mean()
    far = (lower - upper).abs()[query.norm(dim=-1) > 6.0].mean()
    assert far > near


def test_prior_mean_is_fcm_grade_and_observations_are_measured_grades():
    centers, clean, measured = _blobs(0)
    gp = GPMembership(centers, chi=2.0).fit(clean, measured, n_observations=500,
                                            learn_hyperparameters=False)
    assert gp.train_x.shape == clean.shape  # m >= N uses every sample
    torch.testing.assert_close(gp.train_x, clean)
    torch.testing.assert_close(gp.train_y.T, fcm_membership(measured, centers, 2.0))


def test_refactorized_posterior_is_differentiable_and_equals_cached():
    gp = _fitted(seed=3)
    query = torch.randn(10, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(6))
    cached = gp(query)
    fresh = gp(query, refactorize=True)
    torch.testing.assert_close(cached[0], fresh[0])
    (fresh[1] - fresh[0]).sum().backward()
    for p in (gp.raw_lengthscale, gp.raw_outputscale, gp.raw_alpha, gp.raw_chi):
        assert p.grad is not None and bool(torch.isfinite(p.grad).all())


def test_errors():
    centers, clean, measured = _blobs(0)
    with pytest.raises(ValueError, match="chi must be > 1"):
        GPMembership(centers, chi=1.0)
    with pytest.raises(ValueError, match="equal shapes"):
        GPMembership(centers).fit(clean, measured[:-1])
    with pytest.raises(ValueError, match="call fit"):
        GPMembership(centers).factorize()


def test_posterior_functions_script():
    from torch_it2pf.membership import interval_bounds, rbf_posterior

    gp = _fitted(seed=4)
    scripted = torch.jit.script(rbf_posterior)
    query = torch.randn(7, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(7))
    args = (query, gp.train_x, gp.chol, gp.weights, gp.outputscale.detach(),
            gp.lengthscale.detach())
    for got, want in zip(scripted(*args), rbf_posterior(*args), strict=True):
        torch.testing.assert_close(got, want, rtol=0, atol=0)
    torch.jit.script(interval_bounds)
