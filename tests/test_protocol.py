"""Every registry model satisfies one protocol (torch_it2pf.protocol.Regressor)."""

import pytest
import torch

from torch_it2pf import MODEL_NAMES, Prediction, Regressor, make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark

FAST = {
    "neural_network": {"max_epochs": 5, "progress": False},
    "gp_regression": {"max_train_points": 100, "training_iterations": 5, "progress": False},
}
GP_FAST = {"gp_observations": 32, "gp_iterations": 5}


@pytest.fixture(scope="module")
def data():
    return make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=200, seed=5)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_every_model_has_the_same_calls(data, name):
    model = make_model(name, **FAST.get(name, GP_FAST))
    assert isinstance(model, Regressor)
    model.fit(data.x, data.y, data.dt, data.episode_index)
    y = model.predict(data.x, data.dt, data.episode_index, causal=True)
    out = model.predict(data.x, data.dt, data.episode_index, causal=True, details=True)
    assert isinstance(out, Prediction)
    torch.testing.assert_close(out.y, y, rtol=0, atol=0)
    if not model.has_interval:
        assert torch.equal(out.y_lower, y) and torch.equal(out.y_upper, y)
        assert out.firing_lower.shape == (len(y), 0) and out.rule_outputs.shape[-1] == 0
    state = model.init_state(1)
    steps = []
    for t in range(20):
        details, state = model.step_details(data.x[t : t + 1], state)
        steps.append(details.y)
    torch.testing.assert_close(torch.cat(steps), y[:20], rtol=0, atol=1e-12)
