"""Model registry: names, ablation recognition, loading any checkpoint by kind."""

import pytest
import torch

from torch_it2pf.registry import MODEL_NAMES, load_model, make_model, model_name
from torch_it2pf.synthetic import make_coupled_limb_benchmark


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_names_round_trip(name):
    assert model_name(make_model(name)) == name


def test_unknown_name_and_field():
    with pytest.raises(ValueError, match="valid models: gp_it2pfl"):
        make_model("transformer")
    with pytest.raises(ValueError, match="unknown NeuralNetworkConfig fields"):
        make_model("neural_network", n_rules=3)


@pytest.mark.parametrize("name", ["linear_tsk", "neural_network"])
def test_load_model_dispatches_on_kind(tmp_path, name):
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=200, seed=0)
    overrides = {"max_epochs": 5, "progress": False} if name == "neural_network" else {}
    model = make_model(name, **overrides).fit(data.x, data.y, data.dt, data.episode_index)
    model.save(tmp_path / name)
    loaded = load_model(tmp_path / name)
    assert model_name(loaded) == name
    torch.testing.assert_close(loaded.predict(data.x, data.dt), model.predict(data.x, data.dt))
