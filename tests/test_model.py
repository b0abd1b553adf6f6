"""GP-IT2PFL end to end: fit/predict, streaming = causal batch, checkpoints, input validation."""

import dataclasses
import json

import pytest
import torch

from torch_it2pf._checkpoint import CheckpointError
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.synthetic import make_coupled_limb_benchmark

DT = 0.01


@pytest.fixture(scope="module")
def data():
    return make_coupled_limb_benchmark(n_episodes=4, samples_per_episode=300, seed=1)


@pytest.fixture(scope="module")
def model(data):
    train, _ = data.split(test_episodes=[3])
    config = GPIT2PFLConfig(gp_observations=64, gp_iterations=20)
    return GPIT2PFL(config).fit(train.x, train.y, DT, train.episode_index)


def test_fit_beats_mean_predictor_on_held_out_episode(data, model):
    _, test = data.split(test_episodes=[3])
    pred = model.predict(test.x, DT, test.episode_index)
    assert pred.shape == test.y.shape
    mse = (pred - test.y).square().mean()
    baseline = (test.y - test.y.mean(0)).square().mean()
    assert mse < 0.25 * baseline


def test_details_are_consistent(data, model):
    _, test = data.split(test_episodes=[3])
    out = model.predict(test.x, DT, test.episode_index, details=True)
    torch.testing.assert_close(out.y, 0.5 * (out.y_lower + out.y_upper))
    assert bool((out.y_lower <= out.y_upper + 1e-12).all())
    assert bool((out.firing_lower <= out.firing_upper).all())
    assert bool((out.firing_lower >= 0).all()) and bool((out.firing_upper <= 1).all())
    # the crisp output is a convex combination of the rule outputs
    assert bool((out.y <= out.rule_outputs.amax(-1) + 1e-9).all())
    assert bool((out.y >= out.rule_outputs.amin(-1) - 1e-9).all())


def test_streaming_equals_causal_batch_prediction(data, model):
    _, test = data.split(test_episodes=[3])
    batch = model.predict(test.x, DT, causal=True)
    state = model.init_state(1)
    outs = []
    for x_t in test.x:
        y_t, state = model.step(x_t.unsqueeze(0), state)
        outs.append(y_t)
    # float64: one code path, so they agree to rounding (~1e-16), not merely to 1e-6
    torch.testing.assert_close(torch.cat(outs), batch, rtol=0, atol=1e-12)


def test_streams_in_a_batch_are_independent(data, model):
    x = data.x[:50]
    state = model.init_state(2)
    single = model.init_state(1)
    for t in range(50):
        pair = torch.stack([x[t], x[49 - t]])
        y_pair, state = model.step(pair, state)
        y_one, single = model.step(x[t : t + 1], single)
        torch.testing.assert_close(y_pair[:1], y_one, rtol=0, atol=1e-12)


def test_episode_boundaries_restart_the_filter(data, model):
    ep = data.episode_index
    x = data.x
    joint = model.predict(x, DT, ep)
    separate = torch.cat([model.predict(x[ep == e], DT) for e in ep.unique()])
    torch.testing.assert_close(joint, separate, rtol=0, atol=1e-12)


def test_save_load_round_trip(tmp_path, data, model):
    model.metadata = {"input_names": ["x", "y", "z"], "fps": 100}
    model.save(tmp_path / "ckpt")
    loaded = GPIT2PFL.load(tmp_path / "ckpt")
    assert loaded.metadata == model.metadata
    torch.testing.assert_close(
        loaded.predict(data.x, DT), model.predict(data.x, DT), rtol=0, atol=0
    )
    assert loaded.config == model.config


def test_corrupt_checkpoints_raise_clear_errors(tmp_path, model):
    path = model.save(tmp_path / "ckpt")
    tensors = path / "model.safetensors"
    blob = tensors.read_bytes()
    tensors.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(CheckpointError, match="safetensors"):
        GPIT2PFL.load(path)
    tensors.write_bytes(blob)
    config = json.loads((path / "config.json").read_text())
    config["extra"]["n_rules"] = 7
    (path / "config.json").write_text(json.dumps(config))
    with pytest.raises(CheckpointError):
        GPIT2PFL.load(path)
    (path / "config.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="JSON"):
        GPIT2PFL.load(path)
    with pytest.raises(CheckpointError):
        GPIT2PFL.load(tmp_path / "missing")


def test_config_validation():
    with pytest.raises(ValueError, match="chi must be > 1"):
        GPIT2PFLConfig(chi=1.0)
    with pytest.raises(ValueError, match="type_reducer must be one of"):
        GPIT2PFLConfig(type_reducer="centroid")
    with pytest.raises(ValueError, match="needs a temperature"):
        GPIT2PFLConfig(type_reducer="soft")
    with pytest.raises(ValueError, match="beta0 must be in"):
        GPIT2PFLConfig(beta0=1.5)
    with pytest.raises(ValueError, match="rls_prior must be one of"):
        GPIT2PFLConfig(rls_prior="ridge")
    with pytest.raises(ValueError, match="needs beta_star = 0"):
        GPIT2PFLConfig(rls_prior="evidence", beta_star=1.0)
    with pytest.raises(ValueError, match="unknown GPIT2PFLConfig fields"):
        GPIT2PFLConfig.from_dict({"n_rulez": 3})


def test_paper_preset_and_overrides():
    paper = GPIT2PFLConfig.paper(degree=3)
    assert (paper.n_rules, paper.chi, paper.alpha, paper.sigma_eps, paper.degree) == (
        4,
        2.0,
        1.96,
        0.1,
        3,
    )
    assert GPIT2PFLConfig.paper().to_dict() == {
        **GPIT2PFLConfig().to_dict(),
        "n_rules": 4,
        "chi": 2.0,
        "input_margin": None,
        "output_margin": None,
        "innovation_gate": None,
        "gp_fit_float32": False,
        "rls_least_squares": False,
    }
    with pytest.raises(ValueError, match="chi must be > 1"):
        GPIT2PFLConfig.paper(chi=0.5)


def _poke(t, value):
    out = t.clone()
    out[5, 1] = value
    return out


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda x, y: (_poke(x, float("nan")), y), "x contains NaN or inf"),
        (lambda x, y: (x, _poke(y, float("inf"))), "y contains NaN or inf"),
        (lambda x, y: (x[:, 0], y), r"x must be 2-D"),
        (lambda x, y: (x, y[:-3]), "same number of samples"),
        (
            lambda x, y: (torch.cat([x, torch.ones(len(x), 1, dtype=x.dtype)], 1), y),
            "constant column",
        ),
        (lambda x, y: (x[:10], y[:10]), "too few samples for the regressor"),
    ],
)
def test_fit_rejects_bad_input(data, mutate, match):
    x, y = mutate(data.x, data.y)
    with pytest.raises(ValueError, match=match):
        GPIT2PFL(GPIT2PFLConfig(gp_iterations=0)).fit(x, y, DT)


def test_predict_and_step_reject_bad_input(model):
    with pytest.raises(ValueError, match="features but the model was fitted with 3"):
        model.predict(torch.zeros(10, 4, dtype=torch.float64), DT)
    with pytest.raises(ValueError, match="dt must be"):
        model.predict(torch.zeros(10, 3, dtype=torch.float64), -1.0)
    with pytest.raises(ValueError, match="call init_state"):
        model.step(torch.zeros(2, 3), model.init_state(1))
    with pytest.raises(RuntimeError, match="not fitted"):
        GPIT2PFL().predict(torch.zeros(10, 3), DT)


def test_type1_ablation_stores_no_gp_observations(tmp_path, data):
    train, _ = data.split(test_episodes=[3])
    model = GPIT2PFL(GPIT2PFLConfig(membership="type1", n_rules=3)).fit(
        train.x, train.y, DT, train.episode_index
    )
    assert model.membership.train_x.shape[0] == 0 and model.membership.chol.numel() == 0
    loaded = GPIT2PFL.load(model.save(tmp_path / "type1"))
    assert (tmp_path / "type1" / "model.safetensors").stat().st_size < 50_000
    torch.testing.assert_close(
        loaded.predict(train.x[:200], DT), model.predict(train.x[:200], DT), rtol=0, atol=0
    )


@pytest.mark.parametrize("batch", [0, -1, 1.5, True])
def test_init_state_rejects_a_bad_batch_size(model, batch):
    with pytest.raises(ValueError, match="batch size"):
        model.init_state(batch)


def test_step_rejects_a_state_of_the_wrong_kind_or_dtype(data, model):
    state = model.init_state(1)
    x_t = data.x[:1]
    for bad, match in [
        (state._replace(mean=state.mean.float()), "dtype"),
        ({"mean": state.mean}, "StreamState"),
        ((state.mean,), "StreamState"),
    ]:
        with pytest.raises(ValueError, match=match):
            model.step(x_t, bad)


def test_lbfgs_membership_fit_is_a_config_choice(data):
    train, _ = data.split(test_episodes=[3])
    adam = GPIT2PFL(GPIT2PFLConfig(gp_observations=64, gp_iterations=20))
    lbfgs = GPIT2PFL(GPIT2PFLConfig(gp_observations=64, gp_iterations=20, gp_optimizer="lbfgs"))
    for m in (adam, lbfgs):
        m.fit(train.x, train.y, DT, train.episode_index)
    assert not torch.equal(adam.membership.raw_lengthscale, lbfgs.membership.raw_lengthscale)
    # L-BFGS reaches at least the likelihood of 20 Adam steps
    assert (
        float(lbfgs.membership.marginal_log_likelihood().sum())
        >= float(adam.membership.marginal_log_likelihood().sum()) - 1e-9
    )
    with pytest.raises(ValueError, match="gp_optimizer"):
        GPIT2PFLConfig(gp_optimizer="sgd")


def test_float32_gp_iterations_predict_like_the_float64_fit(data):
    train, test = data.split(test_episodes=[3])
    config = GPIT2PFLConfig(gp_observations=64, gp_iterations=20)
    plain = GPIT2PFL(config).fit(train.x, train.y, DT, train.episode_index)
    fast = GPIT2PFL(dataclasses.replace(config, gp_fit_float32=True))
    fast.fit(train.x, train.y, DT, train.episode_index)
    y, y_fast = (m.predict(test.x, DT) for m in (plain, fast))
    assert y_fast.dtype == torch.float64
    torch.testing.assert_close(y_fast, y, rtol=0, atol=1e-6 * float(y.abs().max()))
    assert GPIT2PFLConfig.from_dict(fast.config.to_dict()).gp_fit_float32


@pytest.mark.parametrize("spike", [1000.0, 1e150])
def test_one_glitch_in_the_leader_stream_does_not_poison_the_prediction(data, model, spike):
    """Issue probe: one finite 1000 m (or 1e150) sample threw outputs off by up to 116 m for
    1.5 s (26 s); the default innovation gate rejects it, in the batch and the stream."""
    _, test = data.split(test_episodes=[3])
    clean = model.predict(test.x, DT, causal=True)
    x = test.x.clone()
    x[100, 0] += spike
    spiked = model.predict(x, DT, causal=True)
    assert float((spiked - clean).norm(dim=1).max()) < 0.01
    state, outs = model.init_state(1), []
    for x_t in x[:150]:
        y_t, state = model.step(x_t.unsqueeze(0), state)
        outs.append(y_t)
    torch.testing.assert_close(torch.cat(outs), spiked[:150], rtol=0, atol=1e-12)
