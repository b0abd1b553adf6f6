"""GP membership functions (eq 15-20) against GPyTorch and a direct NumPy evaluation of eq 18."""

from types import SimpleNamespace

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
    clean = torch.cat(
        [c + 0.4 * torch.randn(n_per, 2, generator=gen, dtype=torch.float64) for c in centers]
    )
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
    query = 4.0 * torch.randn(
        2000, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(5)
    )
    lower, upper = gp(query)
    assert bool((lower >= 0).all()) and bool((upper <= 1).all()) and bool((lower <= upper).all())
    # The footprint widens away from the data: far queries have a wider interval than near ones.
    near = (lower - upper).abs()[query.norm(dim=-1) < 1.5].mean()
    far = (lower - upper).abs()[query.norm(dim=-1) > 6.0].mean()
    assert far > near


def test_prior_mean_is_fcm_grade_and_observations_are_measured_grades():
    centers, clean, measured = _blobs(0)
    gp = GPMembership(centers, chi=2.0).fit(
        clean, measured, n_observations=500, learn_hyperparameters=False
    )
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
    args = (
        query,
        gp.train_x,
        gp.chol,
        gp.weights,
        gp.outputscale.detach(),
        gp.lengthscale.detach(),
    )
    for got, want in zip(scripted(*args), rbf_posterior(*args), strict=True):
        torch.testing.assert_close(got, want, rtol=0, atol=0)
    torch.jit.script(interval_bounds)


def _gpytorch_reference(gp: GPMembership, learn_noise: bool):
    """The GPyTorch model and MLL the fit's objective transcribes, at gp's hyperparameters."""
    l = gp.n_rules
    likelihood = gpytorch.likelihoods.GaussianLikelihood(batch_shape=torch.Size([l]))
    train_x = gp.train_x.unsqueeze(0).expand(l, -1, -1)
    with torch.no_grad():
        train_y = gp.train_y
    model = MembershipExactGP(
        train_x, train_y, gp.centers, float(gp.chi.detach()), likelihood
    ).double()
    with torch.no_grad():
        model.covar_module.outputscale = gp.outputscale.detach().clone()
        model.covar_module.base_kernel.lengthscale = gp.lengthscale.detach().reshape(l, 1, 1)
        likelihood.noise = gp.noise_std.detach().pow(2).reshape(l, 1)
    likelihood.raw_noise.requires_grad_(learn_noise)
    model.train()
    likelihood.train()
    return model, likelihood, train_x, train_y


def test_closed_form_mll_and_gradient_equal_gpytorch_autograd():
    from torch_it2pf.membership.gp_membership import _negative_mll

    centers, clean, measured = _blobs(4)
    gp = GPMembership(centers, chi=2.0, outputscale=0.05, lengthscale=0.7, noise_std=0.2)
    gp.fit(clean, measured, n_observations=90, learn_hyperparameters=False)
    model, likelihood, train_x, train_y = _gpytorch_reference(gp, learn_noise=True)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    with gpytorch.settings.fast_computations(False, False, False):
        loss = -mll(model(train_x), train_y)
    loss.sum().backward()
    residual = (gp.train_y - gp.prior(gp.train_x).T).detach()
    sqdist = torch.cdist(gp.train_x, gp.train_x).square()
    raws = [
        model.covar_module.raw_outputscale.detach(),
        model.covar_module.base_kernel.raw_lengthscale.detach().reshape(-1),
        likelihood.noise_covar.raw_noise.detach().reshape(-1),
    ]
    ours, grads = _negative_mll(sqdist, residual, *raws)
    torch.testing.assert_close(ours, loss.detach(), rtol=1e-9, atol=0)
    references = [
        model.covar_module.raw_outputscale.grad,
        model.covar_module.base_kernel.raw_lengthscale.grad.reshape(-1),
        likelihood.noise_covar.raw_noise.grad.reshape(-1),
    ]
    for grad, reference in zip(grads, references, strict=True):
        torch.testing.assert_close(grad, reference, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("learn_noise", [False, True])
def test_adam_fit_follows_the_gpytorch_trajectory(learn_noise):
    """The fit's default (Adam, closed-form gradient) does GPyTorch + autograd's iterations."""
    centers, clean, measured = _blobs(5)
    gp = GPMembership(centers, chi=2.0)
    gp.fit(clean, measured, n_observations=80, learn_hyperparameters=False)
    model, likelihood, train_x, train_y = _gpytorch_reference(gp, learn_noise)
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=0.05)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    for _ in range(30):
        optimizer.zero_grad()
        with gpytorch.settings.fast_computations(False, False, False):
            (-mll(model(train_x), train_y).sum()).backward()
        optimizer.step()
    gp.fit(clean, measured, n_observations=80, n_iter=30, learn_noise=learn_noise)
    with torch.no_grad():
        torch.testing.assert_close(
            gp.outputscale, model.covar_module.outputscale, rtol=1e-9, atol=0
        )
        torch.testing.assert_close(
            gp.lengthscale,
            model.covar_module.base_kernel.lengthscale.reshape(-1),
            rtol=1e-9,
            atol=0,
        )
        torch.testing.assert_close(
            gp.noise_std.square(), likelihood.noise.reshape(-1), rtol=1e-9, atol=0
        )


def test_lbfgs_reaches_at_least_the_adam_likelihood():
    centers, clean, measured = _blobs(6)
    adam = GPMembership(centers, chi=2.0).fit(clean, measured, n_observations=80, n_iter=100)
    lbfgs = GPMembership(centers, chi=2.0).fit(
        clean, measured, n_observations=80, n_iter=100, optimizer="lbfgs"
    )
    assert bool((lbfgs.marginal_log_likelihood() >= adam.marginal_log_likelihood() - 1e-6).all())
    with pytest.raises(ValueError, match="unknown GP optimizer 'sgd'; valid: adam, lbfgs"):
        GPMembership(centers, chi=2.0).fit(clean, measured, optimizer="sgd")


def test_float32_iterations_reach_the_float64_fit_and_fall_back_when_a_factor_fails(monkeypatch):
    """gp_fit_float32: the same likelihood to 1e-6 and hyperparameters to 1e-4 (a float32
    trajectory of the same Adam steps), kept in float64; a failing float32 Cholesky factor
    makes the fit run in float64, bit for bit the plain fit."""
    from torch_it2pf.membership import gp_membership

    centers, clean, measured = _blobs(7)

    def fit(**kwargs):
        gp = GPMembership(centers, chi=2.0)
        return gp.fit(clean, measured, n_observations=80, n_iter=60, **kwargs)

    plain, fast = fit(), fit(fit_float32=True)
    assert fast.raw_outputscale.dtype == torch.float64
    with torch.no_grad():
        gap = (fast.marginal_log_likelihood() - plain.marginal_log_likelihood()).abs().max()
        assert float(gap) < 1e-6
        for name in ("outputscale", "lengthscale"):
            a, b = getattr(fast, name), getattr(plain, name)
            torch.testing.assert_close(a, b, rtol=1e-4, atol=0)
            assert not torch.equal(a, b)  # it did iterate in float32
    original = gp_membership._negative_mll

    def fails_in_float32(sqdist, *args, **kwargs):
        if sqdist.dtype == torch.float32:
            raise torch.linalg.LinAlgError("not positive-definite")
        return original(sqdist, *args, **kwargs)

    monkeypatch.setattr(gp_membership, "_negative_mll", fails_in_float32)
    retried = fit(fit_float32=True)
    for name in ("raw_outputscale", "raw_lengthscale", "raw_noise_std"):
        assert torch.equal(getattr(retried, name), getattr(plain, name))


def test_low_rank_variance_is_within_its_tolerance_at_the_probes():
    from torch_it2pf.membership.cached_posterior import CachedGPPosterior, low_rank_variance

    centers, clean, measured = _blobs(7)
    gp = GPMembership(centers, chi=2.0, lengthscale=1.5).fit(
        clean, measured, n_observations=120, learn_hyperparameters=False
    )
    exact = CachedGPPosterior(gp)
    compressed = CachedGPPosterior(gp)
    rank = low_rank_variance(compressed, clean, tolerance=1e-12)
    assert 0 < rank < 60 and compressed.basis.shape == (3, 120, rank)
    with torch.no_grad():
        prior = gp.prior(clean)
        # the bounds move by alpha * (variance error) / (2 std) at most
        for a, b in zip(compressed(clean, prior), exact(clean, prior), strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-8)
    with pytest.raises(ValueError, match="probes must be"):
        low_rank_variance(compressed, clean[:, :1])


def test_low_rank_inference_defaults_to_the_observation_inputs():
    from torch_it2pf.membership.cached_posterior import CachedGPPosterior, low_rank_variance
    from torch_it2pf.models.inference import low_rank_inference

    centers, clean, measured = _blobs(8)
    gp = GPMembership(centers, chi=2.0, lengthscale=1.5).fit(
        clean, measured, n_observations=120, learn_hyperparameters=False
    )
    core = SimpleNamespace(use_gp=True, gp=CachedGPPosterior(gp))
    reference = CachedGPPosterior(gp)
    assert low_rank_inference(core, tolerance=1e-10) == low_rank_variance(
        reference, gp.train_x, tolerance=1e-10
    )
    torch.testing.assert_close(core.gp.basis, reference.basis, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="needs a GP membership"):
        low_rank_inference(SimpleNamespace(use_gp=False))
