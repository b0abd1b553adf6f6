"""Tests of z-scoring, subtractive clustering and fuzzy c-means against independent references."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torch_it2pf.clustering import (
    ZScore,
    cluster_potentials,
    fcm_membership,
    fuzzy_c_means,
    subtractive_clustering,
)

F64 = torch.float64


def _blobs(centres: np.ndarray, per_blob: int, spread: float, seed: int) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    pts = [c + spread * rng.standard_normal((per_blob, centres.shape[1])) for c in centres]
    return torch.from_numpy(np.concatenate(pts))


# ---------------------------------------------------------------- z-score


def test_zscore_matches_numpy_and_round_trips():
    rng = np.random.default_rng(0)
    x = rng.normal([1.0, -3.0, 10.0], [0.5, 2.0, 7.0], size=(200, 3))
    zs = ZScore().fit(torch.from_numpy(x))
    expected = (x - x.mean(0)) / x.std(0, ddof=1)
    z = zs.transform(torch.from_numpy(x))
    np.testing.assert_allclose(z.numpy(), expected, rtol=1e-12, atol=1e-12)
    batch = torch.from_numpy(x[:24].reshape(2, 4, 3, 3))
    torch.testing.assert_close(zs.inverse_transform(zs(batch)), batch, rtol=1e-12, atol=1e-12)
    loaded = ZScore(3)
    loaded.load_state_dict(zs.state_dict())
    torch.testing.assert_close(loaded.transform(batch), zs.transform(batch), rtol=0, atol=0)
    scripted = torch.jit.script(loaded)
    torch.testing.assert_close(scripted.transform(batch), zs.transform(batch), rtol=0, atol=0)
    torch.testing.assert_close(scripted.inverse_transform(z), torch.from_numpy(x))


def test_zscore_constant_column_names_index_and_name():
    x = torch.randn(50, 4, dtype=F64)
    x[:, 2] = 0.1
    with pytest.raises(ValueError, match=r"column 2 \('foot_z'\)"):
        ZScore().fit(x, names=["a", "b", "foot_z", "d"])
    with pytest.raises(ValueError, match="column 2"):
        ZScore().fit(x)


@pytest.mark.parametrize(
    ("x", "match"),
    [
        (torch.tensor([[0.0, float("nan")], [1.0, 2.0]]), "NaN or inf"),
        (torch.tensor([[0.0, float("inf")], [1.0, 2.0]]), "NaN or inf"),
        (torch.ones(5), r"shape \(N, n\)"),
        (torch.ones(1, 3), "at least 2 rows"),
        (torch.ones(4, 3, dtype=torch.int64), "floating dtype"),
    ],
)
def test_zscore_fit_rejects_bad_input(x, match):
    with pytest.raises(ValueError, match=match):
        ZScore().fit(x)


def test_zscore_transform_checks():
    with pytest.raises(ValueError, match="not fitted"):
        ZScore(2).transform(torch.zeros(3, 2))
    zs = ZScore().fit(torch.randn(10, 2, dtype=F64))
    with pytest.raises(ValueError, match=r"\(\*batch, 2\)"):
        zs.transform(torch.zeros(3, 3, dtype=F64))
    with pytest.raises(ValueError, match="NaN or inf"):
        zs.transform(torch.tensor([[0.0, float("nan")]], dtype=F64))
    with pytest.raises(ValueError, match="built for 2"):
        ZScore(2).fit(torch.randn(10, 3, dtype=F64))


# ---------------------------------------------------------------- subtractive clustering


def _brute_force_potentials(x: np.ndarray, ra: float) -> np.ndarray:
    u = (x - x.min(0)) / (x.max(0) - x.min(0))
    pot = np.zeros(len(u))
    for i in range(len(u)):
        for k in range(len(u)):
            pot[i] += np.exp(-4.0 / ra**2 * np.sum((u[i] - u[k]) ** 2))
    return pot


@pytest.mark.parametrize("ra", [0.3, 0.5])
def test_first_centre_is_highest_potential_point(ra):
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(0, 1, (60, 3)), rng.normal(4, 0.5, (40, 3))])
    pot = _brute_force_potentials(x, ra)
    np.testing.assert_allclose(cluster_potentials(torch.from_numpy(x), ra).numpy(), pot, rtol=1e-12)
    centres = subtractive_clustering(torch.from_numpy(x), radius=ra)
    np.testing.assert_allclose(centres[0].numpy(), x[np.argmax(pot)], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("centres", "radius"),
    [
        ([[0, 0], [10, 10]], 0.5),
        ([[0, 0], [10, 0], [5, 9]], 0.5),
        ([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]], 0.5),
        ([[0, 0, 0], [10, 10, 0], [10, 0, 10], [0, 10, 10], [5, 5, 5]], 0.5),
        ([[0, 0, 0, 0], [10, 0, 0, 0], [0, 10, 0, 0], [0, 0, 10, 0], [10, 10, 10, 10]], 0.5),
        # blobs 1/3 of the range apart merge at ra = 0.5 and separate at ra = 0.2
        ([[0.0], [3.0], [6.0], [9.0]], 0.2),
        ([[0, 0], [3, 0], [6, 0], [9, 0], [0, 5], [9, 5]], (0.2, 0.5)),
    ],
)
def test_subtractive_finds_number_of_blobs(centres, radius):
    centres = np.asarray(centres, dtype=float)
    x = _blobs(centres, per_blob=60, spread=0.3, seed=len(centres))
    found = subtractive_clustering(x, radius=radius)
    assert found.shape == centres.shape
    # every generating centre has exactly one found centre within a few blob spreads
    dist = torch.cdist(torch.from_numpy(centres), found)
    assert bool((dist.min(dim=1).values < 1.0).all())
    assert sorted(dist.argmin(dim=1).tolist()) == list(range(len(centres)))


def test_subtractive_merges_close_blobs_at_default_radius():
    x = _blobs(np.array([[0.0], [3.0], [6.0], [9.0]]), 60, 0.3, seed=4)
    assert subtractive_clustering(x).shape[0] < 4


def _numpy_subclust(x, ra, squash, accept, reject):
    """Loop transcription of Chiu's procedure as MATLAB subclust runs it; counts grey-zone calls."""
    u = (x - x.min(0)) / (x.max(0) - x.min(0))
    alpha, beta = 4.0 / ra**2, 4.0 / (squash * ra) ** 2
    pot = np.array([sum(np.exp(-alpha * np.sum((ui - uk) ** 2)) for uk in u) for ui in u])
    first, centres, grey = pot.max(), [], {"accepted": 0, "rejected": 0}
    while True:
        k = int(np.argmax(pot))
        ratio = pot[k] / first
        if pot[k] <= 0 or ratio <= reject:
            break
        if ratio <= accept:
            d_min = min(np.linalg.norm(u[k] - c) for c in centres) / ra
            if ratio + d_min < 1:
                grey["rejected"] += 1
                pot[k] = 0.0
                continue
            grey["accepted"] += 1
        centres.append(u[k].copy())
        pot = np.maximum(pot - pot[k] * np.exp(-beta * np.sum((u - u[k]) ** 2, axis=1)), 0.0)
    return np.array(centres) * (x.max(0) - x.min(0)) + x.min(0), grey


@pytest.mark.parametrize(("ra", "squash"), [(0.3, 1.25), (0.5, 1.25), (0.4, 2.0), (0.25, 1.0)])
def test_subtractive_matches_loop_transcription(ra, squash):
    rng = np.random.default_rng(5)
    means = rng.uniform(0, 10, (6, 2))
    x = np.concatenate(
        [
            m + rng.standard_normal((k, 2))
            for m, k in zip(means, (40, 30, 25, 20, 12, 8), strict=True)
        ]
    )
    centres = subtractive_clustering(torch.from_numpy(x), radius=ra, squash=squash)
    expected, grey = _numpy_subclust(x, ra, squash, 0.5, 0.15)
    assert grey["accepted"] + grey["rejected"] > 0  # the grey-zone rule was exercised
    np.testing.assert_allclose(centres.numpy(), expected, rtol=1e-12, atol=1e-12)


def test_subtractive_grey_zone_rejects_close_and_accepts_far_candidates():
    # Blobs at 0 (100 points), 0.3 (60) and 1 (30) of the unit range. After the first centre, the
    # blob at 0.3 keeps a potential ratio of about 0.33 (grey zone) but lies only 0.6 ra away:
    # 0.33 + 0.6 < 1, rejected. The blob at 1 has ratio 0.26 (grey zone) and is 2 ra away: accepted.
    rng = np.random.default_rng(6)
    parts = [(0.0, 100), (0.3, 60), (1.0, 30)]
    x = np.concatenate([c + 0.005 * rng.standard_normal(k) for c, k in parts])[:, None]
    centres = subtractive_clustering(torch.from_numpy(x), radius=0.5)
    expected, grey = _numpy_subclust(x, 0.5, 1.25, 0.5, 0.15)
    assert grey["rejected"] > 0 and grey["accepted"] > 0
    assert centres.shape == (2, 1)
    np.testing.assert_allclose(centres.numpy().ravel(), [0.0, 1.0], atol=0.02)
    np.testing.assert_allclose(centres.numpy(), expected, rtol=1e-12)


def test_subtractive_is_affine_equivariant_and_uses_bounds():
    x = _blobs(np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 9.0]]), 40, 0.5, seed=3)
    scale, shift = torch.tensor([2.0, 0.01], dtype=F64), torch.tensor([-5.0, 100.0], dtype=F64)
    torch.testing.assert_close(
        subtractive_clustering(x * scale + shift), subtractive_clustering(x) * scale + shift
    )
    bounds = torch.stack([x.amin(0), x.amax(0)])
    torch.testing.assert_close(subtractive_clustering(x, bounds=bounds), subtractive_clustering(x))
    # wider bounds shrink the data in the unit cube, so a fixed radius merges blobs
    wide = torch.tensor([[-100.0, -100.0], [100.0, 100.0]], dtype=F64)
    assert subtractive_clustering(x, bounds=wide).shape[0] == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"x": torch.tensor([[0.0, 1.0], [1.0, 1.0]])}, "zero range in column 1"),
        ({"x": torch.tensor([[0.0, float("nan")], [1.0, 2.0]])}, "NaN or inf"),
        ({"x": torch.rand(5, 2), "radius": -0.5}, "radius must be positive"),
        ({"x": torch.rand(5, 2), "radius": [0.5, 0.5, 0.5]}, "radius must be a scalar"),
        ({"x": torch.rand(5, 2), "accept": 0.1, "reject": 0.2}, "reject <= accept"),
        ({"x": torch.rand(5, 2), "squash": 0.0}, "squash must be positive"),
        ({"x": torch.rand(5, 2), "bounds": torch.zeros(2, 3)}, r"bounds must have shape \(2, 2\)"),
    ],
)
def test_subtractive_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        subtractive_clustering(**kwargs)


# ---------------------------------------------------------------- fuzzy c-means


def _numpy_fcm(z: np.ndarray, centres: np.ndarray, chi: float, n_iter: int):
    """Direct transcription of eq 6 (with the ratio) and eq 5, and the eq-1 objective."""
    objective = []
    for _ in range(n_iter):
        dist = np.linalg.norm(z[:, None, :] - centres[None], axis=-1)
        w = np.zeros_like(dist)
        for i in range(len(z)):
            for j in range(len(centres)):
                w[i, j] = 1.0 / np.sum((dist[i, j] / dist[i]) ** (2.0 / (chi - 1.0)))
        wc = w**chi
        centres = (wc.T @ z) / wc.sum(0)[:, None]
        d2 = ((z[:, None, :] - centres[None]) ** 2).sum(-1)
        objective.append(np.sum(wc * d2))
    return centres, np.array(objective)


@pytest.mark.parametrize("chi", [1.5, 2.0, 3.0])
def test_fcm_matches_numpy_transcription(chi):
    rng = np.random.default_rng(4)
    z = rng.standard_normal((80, 3))
    init = rng.standard_normal((4, 3))
    result = fuzzy_c_means(
        torch.from_numpy(z), 4, chi=chi, init=torch.from_numpy(init), tol=0.0, max_iter=25
    )
    centres, objective = _numpy_fcm(z, init, chi, 25)
    assert result.n_iter == 25
    np.testing.assert_allclose(result.centers.numpy(), centres, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(result.objective.numpy(), objective, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", range(4))
def test_fcm_objective_never_increases_and_recovers_blobs(seed):
    truth = np.array([[-2.0, -2.0], [2.0, -2.0], [0.0, 2.5]])
    z = _blobs(truth, 100, 0.25, seed)
    result = fuzzy_c_means(z, 3, seed=seed)
    objective = result.objective
    assert bool((objective[1:] <= objective[:-1] * (1 + 1e-12)).all())
    assert result.n_iter < 300
    dist = torch.cdist(torch.from_numpy(truth), result.centers)
    assert sorted(dist.argmin(dim=1).tolist()) == [0, 1, 2]
    assert float(dist.min(dim=1).values.max()) < 0.1
    torch.testing.assert_close(
        result.memberships, fcm_membership(z, result.centers), rtol=0, atol=0
    )


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((torch.randn(3, 2), 4), {}, r"n_clusters must be in \[1, N=3\]"),
        ((torch.randn(10, 2), 2), {"chi": 1.0}, "chi must be > 1"),
        ((torch.tensor([[0.0, float("nan")], [1.0, 1.0]]), 1), {}, "NaN or inf"),
        ((torch.randn(10, 2), 2), {"init": torch.zeros(3, 2)}, r"init must have shape \(2, 2\)"),
        ((torch.randn(10, 2), 2), {"max_iter": 0}, "max_iter >= 1"),
    ],
)
def test_fcm_rejects_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        fuzzy_c_means(*args, **kwargs)


# ---------------------------------------------------------------- membership grade


@settings(max_examples=60, deadline=None)
@given(
    batch=st.lists(st.integers(1, 4), min_size=0, max_size=3),
    n=st.integers(1, 5),
    l=st.integers(1, 6),
    chi=st.sampled_from([1.3, 2.0, 3.5]),
    dtype=st.sampled_from([torch.float32, torch.float64]),
    seed=st.integers(0, 2**31 - 1),
)
def test_fcm_membership_properties(batch, n, l, chi, dtype, seed):
    rng = np.random.default_rng(seed)
    centres = rng.standard_normal((l, n))
    z = rng.standard_normal((*batch, n))
    w = fcm_membership(torch.from_numpy(z).to(dtype), torch.from_numpy(centres).to(dtype), chi)
    assert w.shape == (*batch, l) and w.dtype == dtype
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    assert bool(((w >= 0) & (w <= 1)).all())
    torch.testing.assert_close(w.sum(-1), torch.ones(batch, dtype=dtype), rtol=0, atol=tol)
    dist = np.linalg.norm(z[..., None, :] - centres, axis=-1)
    ratio = (dist[..., :, None] / dist[..., None, :]) ** (2.0 / (chi - 1.0))
    expected = 1.0 / ratio.sum(-1)
    np.testing.assert_allclose(w.double().numpy(), expected, rtol=100 * tol, atol=tol)
    # a point exactly on centre j belongs to it alone
    j = int(rng.integers(l))
    on = fcm_membership(
        torch.from_numpy(centres[j]).to(dtype), torch.from_numpy(centres).to(dtype), chi
    )
    assert float(on[j]) == 1.0
    assert float(on.sum() - on[j]) < 1e-30


def test_fcm_membership_gradients_finite_on_and_near_centre():
    centres = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]], dtype=F64)
    for offset in (0.0, 1e-200, 1e-9):
        z = (centres[1] + offset).clone().requires_grad_(True)
        w = fcm_membership(z, centres, 2.0)
        (grad,) = torch.autograd.grad((w * torch.tensor([1.0, 2.0, 3.0], dtype=F64)).sum(), z)
        assert bool(torch.isfinite(grad).all())
        assert float(grad.abs().max()) < 1e-6  # w is flat (saturated at 1) at the centre


def test_fcm_membership_gradcheck_and_script():
    centres = torch.tensor([[0.0, 0.0], [1.0, 0.5], [-1.0, 2.0]], dtype=F64)
    z = torch.tensor([[0.3, 0.2], [2.0, -1.0]], dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda q: fcm_membership(q, centres, 2.5), (z,))
    scripted = torch.jit.script(fcm_membership)
    torch.testing.assert_close(
        scripted(z, centres, 2.5), fcm_membership(z, centres, 2.5), rtol=0, atol=0
    )


@pytest.mark.parametrize(
    ("z", "c", "chi", "match"),
    [
        (torch.zeros(3, 2), torch.zeros(2, 3), 2.0, r"\(\*batch, 3\)"),
        (torch.zeros(3, 2), torch.zeros(2), 2.0, r"centers must have shape \(l, n\)"),
        (torch.zeros(3, 2), torch.zeros(2, 2), 0.5, "chi must be > 1"),
        (torch.full((3, 2), float("nan")), torch.zeros(2, 2), 2.0, "NaN or inf"),
        (torch.zeros(3, 2), torch.zeros(2, 2, dtype=F64), 2.0, "dtype"),
    ],
)
def test_fcm_membership_rejects_bad_input(z, c, chi, match):
    with pytest.raises(ValueError, match=match):
        fcm_membership(z, c, chi)


@pytest.mark.parametrize("chi", [2.0, 1.5])
def test_fcm_memberships_are_eq6_of_the_final_centres_bit_for_bit(chi):
    """The loop's grades from shared distances are ``fcm_membership``'s numbers exactly."""
    z = _blobs(np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 1.0], [0.0, 3.0, -1.0]]), 200, 0.7, 3)
    result = fuzzy_c_means(z, 3, chi=chi, max_iter=40)
    assert torch.equal(result.memberships, fcm_membership(z, result.centers, chi))
