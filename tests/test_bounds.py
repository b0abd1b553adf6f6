"""Bounded extrapolation (models/bounds.py) and the one inference module (models/inference.py)."""

from pathlib import Path

import numpy as np
import pytest
import torch

from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig, soft_clamp, support_bounds
from torch_it2pf.synthetic import make_coupled_limb_benchmark

GOLDEN = Path(__file__).parent / "data" / "paper_predictions_5e49a68.npz"


@pytest.fixture(scope="module")
def data():
    return make_coupled_limb_benchmark(n_episodes=4, samples_per_episode=300, seed=1)


@pytest.fixture(scope="module")
def model(data):
    train, _ = data.split(test_episodes=[3])
    config = GPIT2PFLConfig(gp_observations=64, gp_iterations=20)
    return GPIT2PFL(config).fit(train.x, train.y, data.dt, train.episode_index)


def test_soft_clamp_is_identity_inside_monotone_bounded_and_c1():
    lower, upper, margin = torch.tensor([-1.0]), torch.tensor([2.0]), torch.tensor([0.5])
    x = torch.linspace(-50.0, 50.0, 20001, dtype=torch.float64).unsqueeze(-1)
    y = soft_clamp(x, lower.double(), upper.double(), margin.double())
    inside = (x >= -1.0) & (x <= 2.0)
    assert torch.equal(y[inside], x[inside])
    assert bool((y.diff(dim=0) >= 0).all())
    assert float(y.max()) <= 2.5 and float(y.min()) >= -1.5
    # slope 1 on both sides of each end of the range (continuous first derivative)
    for end in (-1.0, 2.0):
        h = 1e-6
        pts = torch.tensor([[end - h], [end], [end + h]], dtype=torch.float64)
        vals = soft_clamp(pts, lower.double(), upper.double(), margin.double()).flatten()
        assert float((vals[1] - vals[0]) / h) == pytest.approx(1.0, abs=1e-5)
        assert float((vals[2] - vals[1]) / h) == pytest.approx(1.0, abs=1e-5)


def test_support_bounds_floor_the_margin_of_a_constant_column():
    values = torch.tensor([[0.0, 1.0], [2.0, 1.0]], dtype=torch.float64)
    lower, upper, margin = support_bounds(values, 0.25)
    assert lower.tolist() == [0.0, 1.0] and upper.tolist() == [2.0, 1.0]
    assert margin[0] == 0.5 and 0 < margin[1] < 1e-7


def test_outputs_stay_bounded_on_inputs_ten_times_outside_the_training_range(data, model):
    train, test = data.split(test_episodes=[3])
    centre = train.x.mean(0)
    far = centre + 10.0 * (test.x - centre)
    span = train.y.amax(0) - train.y.amin(0)
    out = model.predict(far, data.dt, test.episode_index, details=True)
    for y in (out.y, out.y_lower, out.y_upper):
        assert bool((y <= train.y.amax(0) + 0.1 * span + 1e-9).all())
        assert bool((y >= train.y.amin(0) - 0.1 * span - 1e-9).all())
    unbounded = GPIT2PFL(
        GPIT2PFLConfig(gp_observations=64, gp_iterations=20, input_margin=None, output_margin=None)
    )
    unbounded.fit(train.x, train.y, data.dt, train.episode_index)
    wild = unbounded.predict(far, data.dt, test.episode_index)
    # without the guards the same inputs leave the training range by several spans
    assert float(((wild - train.y.amax(0)) / span).max()) > 1.0


def test_guards_leave_training_predictions_unchanged(data, model):
    train, _ = data.split(test_episodes=[3])
    config = GPIT2PFLConfig(gp_observations=64, gp_iterations=20, input_margin=None)
    plain = GPIT2PFL(config).fit(train.x, train.y, data.dt, train.episode_index)
    torch.testing.assert_close(
        model.predict(train.x, data.dt, train.episode_index),
        plain.predict(train.x, data.dt, train.episode_index),
        rtol=0,
        atol=1e-12,
    )


def test_paper_config_reproduces_the_predictions_before_the_guards():
    """``paper()`` (no guards) against predictions saved from the model at commit 5e49a68."""
    golden = np.load(GOLDEN)
    data = make_coupled_limb_benchmark(seed=0)
    train = data.episode_index < 6
    configs = {
        "paper": GPIT2PFLConfig.paper(),
        "type1": GPIT2PFLConfig.paper(membership="type1"),
        "soft": GPIT2PFLConfig.paper(type_reducer="soft", temperature=0.05),
    }
    for name, config in configs.items():
        fitted = GPIT2PFL(config).fit(
            data.x[train], data.y[train], data.dt, data.episode_index[train]
        )
        rows = slice(0, golden[name].shape[1])
        out = fitted.predict(
            data.x[~train][rows], data.dt, data.episode_index[~train][rows], details=True
        )
        got = torch.stack([out.y, out.y_lower, out.y_upper]).numpy()
        np.testing.assert_allclose(got, golden[name], rtol=0, atol=1e-9, err_msg=name)


def test_inference_module_is_rebuilt_when_a_buffer_changes(data, model):
    fitted = GPIT2PFL(model.config).fit(*_train(data))
    _, test = data.split(test_episodes=[3])
    before = fitted.predict(test.x, data.dt)
    with torch.no_grad():
        fitted.rls.H.mul_(0.5)
    after = fitted.predict(test.x, data.dt)
    assert not torch.allclose(before, after)


def test_differentiable_substitution_equals_the_cached_module(data, model):
    """Tuning's path (factors recomputed, buffers substituted) gives the same numbers."""
    _, test = data.split(test_episodes=[3])
    kin = model.features(test.x, data.dt)
    cached = model.infer(kin)
    substituted = model.infer(kin, consequents=model.consequents(), refactorize=True)
    for a, b in zip(cached, substituted, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-10)


def test_step_details_equal_batch_details(data, model):
    _, test = data.split(test_episodes=[3])
    batch = model.predict(test.x[:40], data.dt, causal=True, details=True)
    state = model.init_state(1)
    for t in range(40):
        step, state = model.step_details(test.x[t : t + 1], state)
        for a, b in zip(step, batch, strict=True):
            torch.testing.assert_close(a[0], b[t], rtol=0, atol=1e-12)


def _train(data):
    train, _ = data.split(test_episodes=[3])
    return train.x, train.y, data.dt, train.episode_index


def test_tuning_substitutes_every_fitted_buffer_of_the_inference_module(model):
    """functional_call leaves a buffer it is not given as built: every buffer that depends on
    fitted values must come from inference_tensors, or its gradient would be lost in tuning."""
    from torch_it2pf.models import inference_tensors

    core = model.inference()
    # constants of the structure (vertex codes, the regressor's affine map, the filter) and the
    # opt-in low-rank variance basis of deployed copies
    structural = {"vertices", "regressor_map", "gp.basis"} | {
        name for name, _ in core.named_buffers() if name.startswith("derivative_filter.")
    }
    given = set(inference_tensors(model))
    assert {name for name, _ in core.named_buffers()} - structural <= given
    assert given <= {name for name, _ in core.named_buffers()}
