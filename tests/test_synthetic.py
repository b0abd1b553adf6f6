"""The synthetic coupled-limb benchmark: layout, seeding, noise and tremor levels, coupling."""

import numpy as np
import pytest
import torch

from torch_it2pf.synthetic import make_coupled_limb_benchmark


@pytest.fixture(scope="module")
def data():
    return make_coupled_limb_benchmark()


@pytest.mark.parametrize(("n_inputs", "n_outputs"), [(3, 3), (4, 4), (3, 4)])
def test_shapes_and_names(n_inputs, n_outputs):
    d = make_coupled_limb_benchmark(
        n_episodes=3, samples_per_episode=200, n_inputs=n_inputs, n_outputs=n_outputs
    )
    assert d.x.shape == d.x_clean.shape == (600, n_inputs)
    assert d.y.shape == d.y_clean.shape == (600, n_outputs)
    assert d.episode_index.shape == d.phase.shape == d.time.shape == (600,)
    assert d.x.dtype == torch.float64 and d.episode_index.dtype == torch.int64
    assert d.input_names == ("x", "y", "z", "theta")[:n_inputs]
    assert d.output_names == ("x", "y", "z", "theta")[:n_outputs]
    assert torch.isfinite(d.x).all() and torch.isfinite(d.y).all()


def test_episodes_contiguous_with_time_and_phases(data):
    ep = data.episode_index.numpy()
    assert data.episodes == list(range(8))
    np.testing.assert_array_equal(ep, np.repeat(np.arange(8), 1000))
    for e in range(8):
        rows = ep == e
        np.testing.assert_allclose(data.time.numpy()[rows], np.arange(1000) * 0.01)
        phase = data.phase.numpy()[rows]
        assert phase[0] == 0 and phase[-1] == 3
        assert set(np.diff(phase)) <= {0, 1}  # reach, grasp, transport, release in order


def test_seeding_reproducible_and_episodes_independent():
    a = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=300, seed=5)
    b = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=300, seed=5)
    c = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=300, seed=6)
    longer = make_coupled_limb_benchmark(n_episodes=5, samples_per_episode=300, seed=5)
    assert torch.equal(a.x, b.x) and torch.equal(a.y, b.y)
    assert (a.x - c.x).abs().max() > 0.01
    assert torch.equal(longer.select([0, 1, 2]).y, a.y)  # episode k depends on (seed, k) only


def test_measurement_noise_level_as_configured():
    d = make_coupled_limb_benchmark(noise_std=(0.004, 0.001), seed=1)
    # sample std of 24000 normal draws: relative standard error 1/sqrt(2 * 24000) = 0.5 %
    assert float((d.x - d.x_clean).std()) == pytest.approx(0.004, rel=0.03)
    assert float((d.y - d.y_clean).std()) == pytest.approx(0.001, rel=0.03)
    assert float((d.x - d.x_clean).mean()) == pytest.approx(0.0, abs=1e-4)
    quiet = make_coupled_limb_benchmark(noise_std=0.0, seed=1)
    assert torch.equal(quiet.x, quiet.x_clean) and torch.equal(quiet.y, quiet.y_clean)
    assert torch.equal(quiet.x_clean, d.x_clean)  # noise levels do not change the motion


def test_tremor_rms_and_band():
    still = make_coupled_limb_benchmark(noise_std=0.0, tremor_std=0.0, seed=2)
    shaky = make_coupled_limb_benchmark(noise_std=0.0, tremor_std=(0.002, 0.001), seed=2)
    tremor = (shaky.x - still.x).numpy()
    assert np.sqrt(np.mean(tremor**2)) == pytest.approx(0.002, rel=0.1)
    assert np.sqrt(np.mean((shaky.y - still.y).numpy() ** 2)) == pytest.approx(0.001, rel=0.1)
    spectrum = np.abs(np.fft.rfft(tremor[:1000], axis=0)) ** 2
    freqs = np.fft.rfftfreq(1000, d=0.01)
    band = (freqs >= 8) & (freqs <= 12)
    assert spectrum[band].sum() / spectrum.sum() > 0.95  # physiological tremor band


def test_motion_is_smooth_and_coupled(data):
    same_episode = (data.episode_index[1:] == data.episode_index[:-1]).numpy()
    for clean in (data.x_clean, data.y_clean):
        steps = np.abs(np.diff(clean.numpy(), axis=0))[same_episode]
        assert steps.max() < 0.01  # no jumps at regime switches: < 1 m/s at dt = 0.01 s
    transport = (data.phase == 2).numpy()
    gap = np.linalg.norm((data.y_clean - data.x_clean).numpy()[transport], axis=1)
    assert gap.min() > 0.08 and gap.max() < 0.17  # the object (12-16 cm) stays between plates
    reach = (data.phase == 0).numpy()
    # the leader works on the right (y < 0), the follower mirrors it on the left
    assert (data.x_clean[reach, 1] < 0).all() and (data.y_clean[reach, 1] > 0).all()


def test_follower_depends_on_leader_velocity():
    # in reach the follower's x mirrors the leader's with a lag: their gap tracks -tau * v_x
    d = make_coupled_limb_benchmark(n_episodes=1, noise_std=0.0, tremor_std=0.0)
    reach = np.flatnonzero(d.phase.numpy() == 0)
    speed = np.linalg.norm(np.gradient(d.x_clean.numpy()[reach], axis=0), axis=1) / 0.01
    assert speed.max() > 0.1
    gap = (d.y_clean[reach, 0] - d.x_clean[reach, 0]).numpy()
    assert np.corrcoef(gap, -np.gradient(d.x_clean.numpy()[reach, 0]))[0, 1] > 0.8


def test_split(data):
    train, test = data.split()
    assert train.episodes == [0, 1, 2, 3, 4, 5] and test.episodes == [6, 7]
    assert train.x.shape == (6000, 3) and test.y.shape == (2000, 3)
    assert torch.equal(test.x, data.x[6000:])
    train, test = data.split([0, 3])
    assert test.episodes == [0, 3] and train.episodes == [1, 2, 4, 5, 6, 7]
    with pytest.raises(ValueError, match=r"unknown episode ids \[9\]"):
        data.split([9])
    with pytest.raises(ValueError, match="needs training and test episodes"):
        data.split(list(range(8)))


def test_argument_errors():
    with pytest.raises(ValueError, match="must be 3 or 4"):
        make_coupled_limb_benchmark(n_inputs=5)
    with pytest.raises(ValueError, match="samples_per_episode >= 20"):
        make_coupled_limb_benchmark(samples_per_episode=5)
    with pytest.raises(ValueError, match="must be >= 0"):
        make_coupled_limb_benchmark(noise_std=-0.1)
