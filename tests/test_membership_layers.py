"""Membership layers: Gaussian IT2 sets against their envelope definition, the FCM type-1 layer,
the GP membership through the common interface, normalised firing, gradcheck and TorchScript."""

import numpy as np
import pytest
import torch

from torch_it2pf.clustering import fcm_membership
from torch_it2pf.membership import (
    FCMMembership,
    GaussianIT2Membership,
    GPMembership,
    MembershipLayer,
    normalized_firing,
)

F64 = torch.float64


def _envelope(
    z: np.ndarray, centers: np.ndarray, sigma: np.ndarray, spread: np.ndarray, uncertainty: str
) -> tuple[np.ndarray, np.ndarray]:
    """Lower / upper firing as inf / sup over the primary Gaussians on a fine grid of the uncertain
    parameter (per input), then the product over inputs (independent of the closed form)."""
    grid = np.linspace(0.0, 1.0, 4001)
    lower = np.ones((z.shape[0], centers.shape[0]))
    upper = np.ones_like(lower)
    for j in range(centers.shape[0]):
        for k in range(centers.shape[1]):
            c, s, r = centers[j, k], sigma[j, k], spread[j, k]
            if uncertainty == "std":
                narrow, wide = s / (1 + r), s * (1 + r)
                stds, means = narrow + grid * (wide - narrow), np.full_like(grid, c)
            else:
                stds, means = np.full_like(grid, s), c - r * s + grid * 2 * r * s
            grades = np.exp(-((z[:, k, None] - means) ** 2) / (2 * stds**2))
            lower[:, j] *= grades.min(1)
            upper[:, j] *= grades.max(1)
    return lower, upper


@pytest.mark.parametrize("uncertainty", ["std", "mean"])
def test_gaussian_it2_matches_its_envelope_definition(uncertainty):
    gen = torch.Generator().manual_seed(0)
    centers = torch.randn(3, 2, generator=gen, dtype=F64)
    width = 0.5 + torch.rand(3, 2, generator=gen, dtype=F64)
    spread = 0.1 + 0.4 * torch.rand(3, 2, generator=gen, dtype=F64)
    layer = GaussianIT2Membership(centers, width, spread, uncertainty=uncertainty)
    torch.testing.assert_close(layer.width, width, rtol=1e-12, atol=0)
    torch.testing.assert_close(layer.spread, spread, rtol=1e-12, atol=0)
    z = 1.5 * torch.randn(200, 2, generator=gen, dtype=F64)
    z[0] = centers[1]  # a point on a centre: the upper bound of that rule is 1
    with torch.no_grad():
        lower, upper = layer(z)
    assert lower.shape == upper.shape == (200, 3)
    ref_lower, ref_upper = _envelope(
        z.numpy(), centers.numpy(), width.numpy(), spread.numpy(), uncertainty
    )
    # the infimum is attained at an end of the parameter interval, which the grid holds; the
    # supremum's maximiser is within half a grid step (1/8000 of the interval) of a grid point
    np.testing.assert_allclose(lower.numpy(), ref_lower, rtol=0, atol=1e-12)
    np.testing.assert_allclose(upper.numpy(), ref_upper, rtol=0, atol=1e-6)
    assert bool((lower <= upper).all()) and bool((lower > 0).all()) and bool((upper <= 1).all())
    assert float(upper[0, 1]) == 1.0
    assert float((upper - lower).mean()) > 0.01  # a real footprint of uncertainty


def test_gaussian_it2_gradcheck():
    gen = torch.Generator().manual_seed(1)
    centers = torch.randn(2, 3, generator=gen, dtype=F64)
    z = torch.randn(5, 3, generator=gen, dtype=F64).requires_grad_(True)
    for uncertainty in ("std", "mean"):
        layer = GaussianIT2Membership(centers, 0.8, 0.2, uncertainty=uncertainty)
        params = tuple(
            p.detach().clone().requires_grad_(True)
            for p in (layer.centers, layer.raw_width, layer.raw_spread)
        )

        def f(c, raw_width, raw_spread, z, layer=layer):
            values = {"centers": c, "raw_width": raw_width, "raw_spread": raw_spread}
            return torch.func.functional_call(layer, values, (z,))

        # random points sit off the kinks of the "mean" set (|z - c| = r sigma)
        assert torch.autograd.gradcheck(f, (*params, z), eps=1e-6, atol=1e-9, rtol=1e-6)


def test_fcm_layer_is_the_fcm_grade_twice_and_scripts():
    gen = torch.Generator().manual_seed(2)
    centers = torch.randn(4, 2, generator=gen, dtype=F64)
    z = torch.randn(3, 7, 2, generator=gen, dtype=F64)
    layer = FCMMembership(centers, chi=1.5)
    assert float(layer.chi) == pytest.approx(1.5, rel=1e-15)
    lower, upper = layer(z)
    assert lower is upper
    torch.testing.assert_close(lower, fcm_membership(z, centers, 1.5), rtol=1e-14, atol=0)
    torch.testing.assert_close(lower.sum(-1), torch.ones(3, 7, dtype=F64), rtol=0, atol=1e-15)
    assert not any(True for _ in layer.parameters())
    learnable = FCMMembership(centers, chi=1.5, learn_centers=True, learn_chi=True)
    assert [name for name, _ in learnable.named_parameters()] == ["centers", "raw_chi"]
    scripted = torch.jit.script(layer)
    torch.testing.assert_close(scripted(z)[0], lower, rtol=0, atol=0)


def test_fcm_layer_gradcheck_in_centres_and_chi():
    gen = torch.Generator().manual_seed(5)
    layer = FCMMembership(
        torch.randn(3, 2, generator=gen, dtype=F64), chi=1.8, learn_centers=True, learn_chi=True
    )
    z = torch.randn(6, 2, generator=gen, dtype=F64).requires_grad_(True)
    params = tuple(p.detach().clone().requires_grad_(True) for p in (layer.centers, layer.raw_chi))

    def f(centers, raw_chi, z):
        values = {"centers": centers, "raw_chi": raw_chi}
        return torch.func.functional_call(layer, values, (z,))[0]

    assert torch.autograd.gradcheck(f, (*params, z), eps=1e-6, atol=1e-9, rtol=1e-6)


def test_gaussian_layer_scripts():
    gen = torch.Generator().manual_seed(3)
    z = torch.randn(6, 2, generator=gen, dtype=F64)
    for uncertainty in ("std", "mean"):
        layer = GaussianIT2Membership(
            torch.randn(3, 2, generator=gen, dtype=F64), uncertainty=uncertainty
        )
        scripted = torch.jit.script(layer)
        for got, want in zip(scripted(z), layer(z), strict=True):
            torch.testing.assert_close(got, want, rtol=0, atol=0)


def test_gp_membership_has_the_common_interface():
    gen = torch.Generator().manual_seed(4)
    centers = torch.randn(3, 2, generator=gen, dtype=F64)
    z = torch.randn(120, 2, generator=gen, dtype=F64)
    gp = GPMembership(centers, chi=2.0).fit(
        z,
        z + 0.05 * torch.randn(120, 2, generator=gen, dtype=F64),
        n_observations=40,
        learn_hyperparameters=False,
    )
    assert isinstance(gp, MembershipLayer)
    assert isinstance(GaussianIT2Membership(centers), MembershipLayer)
    assert isinstance(FCMMembership(centers), MembershipLayer)
    assert (gp.n_rules, gp.n_inputs) == (3, 2)
    query = torch.randn(4, 5, 2, generator=gen, dtype=F64)
    lower, upper = gp(query)
    mean, std = gp.posterior(query)
    torch.testing.assert_close(lower, (mean - gp.alpha * std).clamp(0, 1), rtol=0, atol=1e-15)
    torch.testing.assert_close(upper, (mean + gp.alpha * std).clamp(0, 1), rtol=0, atol=1e-15)


def test_normalized_firing():
    lower = torch.tensor([[0.1, 0.3, 0.0], [0.0, 0.0, 0.0]], dtype=F64)
    upper = torch.tensor([[0.3, 0.5, 0.2], [0.0, 0.0, 0.0]], dtype=F64)
    w = normalized_firing(lower, upper)
    torch.testing.assert_close(
        w[0], torch.tensor([0.2, 0.4, 0.1], dtype=F64) / 0.7, rtol=0, atol=1e-15
    )
    assert torch.equal(w[1], torch.zeros(3, dtype=F64))  # nothing fires: no rule is updated
    grade = fcm_membership(torch.randn(5, 2, dtype=F64), torch.randn(3, 2, dtype=F64))
    torch.testing.assert_close(normalized_firing(grade, grade), grade, rtol=0, atol=1e-15)
    scripted = torch.jit.script(normalized_firing)
    torch.testing.assert_close(scripted(lower, upper), w, rtol=0, atol=0)


def test_bad_input_raises_clear_errors():
    centers = torch.zeros(2, 3, dtype=F64)
    with pytest.raises(ValueError, match="unknown uncertainty"):
        GaussianIT2Membership(centers, uncertainty="height")
    with pytest.raises(ValueError, match="width must be finite and > 0"):
        GaussianIT2Membership(centers, width=0.0)
    with pytest.raises(ValueError, match="does not broadcast"):
        GaussianIT2Membership(centers, spread=torch.ones(4, dtype=F64))
    with pytest.raises(ValueError, match="centers must be a tensor of shape"):
        GaussianIT2Membership(torch.zeros(3, dtype=F64))
    with pytest.raises(ValueError, match="chi must be finite and > 1"):
        FCMMembership(centers, chi=1.0)
    with pytest.raises(ValueError, match="finite"):
        FCMMembership(centers * np.nan)
    layer = GaussianIT2Membership(centers)
    with pytest.raises(ValueError, match=r"z must have shape \(\*batch, 3\)"):
        layer(torch.zeros(4, 2, dtype=F64))
    with pytest.raises(ValueError, match="dtype"):
        layer(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="NaN"):
        FCMMembership(centers)(torch.full((1, 3), np.nan, dtype=F64))
