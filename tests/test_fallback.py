"""The uncertainty fallback (models/fallback.py): checked against the eager GP membership."""

import pytest
import torch

from torch_it2pf.export import export_model
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.synthetic import make_coupled_limb_benchmark

QUANTILE = 0.9


@pytest.fixture(scope="module")
def data():
    return make_coupled_limb_benchmark(n_episodes=4, samples_per_episode=300, seed=1)


def _fit(data, **overrides):
    train, _ = data.split(test_episodes=[3])
    config = GPIT2PFLConfig(gp_observations=64, gp_iterations=20, **overrides)
    return GPIT2PFL(config).fit(train.x, train.y, data.dt, train.episode_index)


@pytest.fixture(scope="module")
def pair(data):
    return _fit(data), _fit(data, fallback_quantile=QUANTILE)


def _reference(model, x, dt, episodes):
    """Excess uncertainty ``e (N, 1)`` and estimate ``c (N, p)`` of models/fallback.py, from the
    eager ``GPMembership.posterior`` (not the cached factors the inference module uses)."""
    kin = model.features(x, dt, episodes)
    gp = model.membership
    prior = gp.prior(kin.position)
    _, std = gp.posterior(kin.position)
    u = (prior * std.square() / gp.outputscale).sum(-1, keepdim=True)
    ref = model.fallback_reference
    excess = ((u - ref) / (1 - ref)).clamp(0, 1)
    estimate = prior @ model.fallback_means * model.output_std + model.output_mean
    return excess, estimate


def test_rule_means_are_the_fcm_weighted_training_means(data, pair):
    _, model = pair
    train, _ = data.split(test_episodes=[3])
    kin = model.features(train.x, data.dt, train.episode_index)
    w = model.membership.prior(kin.position)
    y = (train.y - model.output_mean) / model.output_std
    for j in range(model.n_rules):
        expected = (w[:, j : j + 1] * y).sum(0) / w[:, j].sum()
        torch.testing.assert_close(model.fallback_means[j], expected, rtol=1e-12, atol=1e-12)


def test_in_distribution_frames_are_unchanged_and_far_frames_take_the_estimate(data, pair):
    plain, model = pair
    train, test = data.split(test_episodes=[3])
    with torch.no_grad():
        excess, _ = _reference(model, train.x, data.dt, train.episode_index)
        same = model.predict(train.x, data.dt, train.episode_index)
        before = plain.predict(train.x, data.dt, train.episode_index)
    inside = excess.squeeze(-1) == 0
    assert float(inside.double().mean()) >= QUANTILE - 0.02  # the quantile, up to the sampling
    torch.testing.assert_close(same[inside], before[inside], rtol=0, atol=1e-12)

    centre = train.x.mean(0)
    far = centre + 10.0 * (test.x - centre)
    with torch.no_grad():
        excess, estimate = _reference(model, far, data.dt, test.episode_index)
        out = model.predict(far, data.dt, test.episode_index, details=True)
        unblended = plain.predict(far, data.dt, test.episode_index, details=True)
    assert float(excess.min()) > 0.99  # the GP variance is back at its prior far away
    # the blend of the fallback-free interval and the estimate, before the output guard
    expected = torch.lerp(unblended.y, estimate, excess)
    inside_guard = (expected - out.y).abs().amax(-1) < 1e-9
    assert float(inside_guard.double().mean()) > 0.5
    torch.testing.assert_close(out.y[inside_guard], expected[inside_guard], atol=1e-9, rtol=0)
    assert bool((out.y_lower <= out.y_upper + 1e-12).all())
    # farther out than the unblended model: closer to the estimate on every frame
    assert bool(((out.y - estimate).abs() <= (unblended.y - estimate).abs() + 1e-9).all())


def test_exported_and_reloaded_models_keep_the_fallback(data, pair, tmp_path):
    plain, model = pair
    _, test = data.split(test_episodes=[3])
    far = test.x * 5.0
    with torch.no_grad():
        eager = model.predict(far, data.dt, test.episode_index)
        # the fallback moves these predictions, so an export that lost it would differ
        moved = (eager - plain.predict(far, data.dt, test.episode_index)).abs().max()
    assert float(moved) > 1e-3
    for low_rank in (False, None):
        module = export_model(model, tmp_path / "m.pt", low_rank=low_rank)
        with torch.no_grad():
            scripted = module(far.unsqueeze(0)).squeeze(0)
        torch.testing.assert_close(scripted, eager, atol=1e-8, rtol=0)
    model.save(tmp_path / "ckpt")
    loaded = GPIT2PFL.load(tmp_path / "ckpt")
    with torch.no_grad():
        torch.testing.assert_close(
            loaded.predict(far, data.dt, test.episode_index), eager, atol=0, rtol=0
        )


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"fallback_quantile": 1.0}, "fallback_quantile must be in"),
        ({"fallback_quantile": 0.9, "membership": "type1"}, "needs the GP membership"),
    ],
)
def test_bad_fallback_settings_are_refused(overrides, match):
    with pytest.raises(ValueError, match=match):
        GPIT2PFLConfig(**overrides)
