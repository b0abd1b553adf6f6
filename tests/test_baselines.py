"""NN and GP regression baselines: accuracy, GP weights vs GPyTorch, features, streaming,
checkpoints and input validation."""

import json
import math

import gpytorch
import numpy as np
import pytest
import torch

from torch_it2pf._checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from torch_it2pf.baselines import (
    GPRegressor,
    GPRegressorConfig,
    NeuralNetworkConfig,
    NeuralNetworkRegressor,
)
from torch_it2pf.baselines._exact_gp import rbf_posterior_mean
from torch_it2pf.baselines._features import backward_difference, backward_difference_step
from torch_it2pf.baselines.neural_network import validation_split
from torch_it2pf.linalg import rbf_kernel
from torch_it2pf.synthetic import make_coupled_limb_benchmark

DT = 0.02
NN_FAST = dict(progress=False, max_epochs=150, batch_size=64, learning_rate=1e-2)
GP_FAST = dict(progress=False, max_train_points=300, training_iterations=50)


def smooth_problem(n_episodes=6, length=150, seed=0):
    """Lissajous input trajectories in [-1, 1]^3, a smooth nonlinear map, 0.01 noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)[:, None] * DT
    x = np.concatenate(
        [
            np.sin(2 * np.pi * rng.uniform(0.3, 0.8, 3) * t + rng.uniform(0, 2 * np.pi, 3))
            for _ in range(n_episodes)
        ]
    )
    y = np.column_stack(
        [
            np.sin(x[:, 0]) + x[:, 1] * x[:, 2],
            np.tanh(2 * x[:, 1]) - 0.5 * x[:, 0] ** 2,
            np.cos(x[:, 2]) * x[:, 0],
        ]
    )
    y += 0.01 * rng.standard_normal(y.shape)
    episodes = torch.arange(n_episodes).repeat_interleave(length)
    return torch.from_numpy(x), torch.from_numpy(y), episodes


@pytest.fixture(scope="module")
def problem():
    x, y, ep = smooth_problem()
    train = ep < 5
    return {
        "x": x[train],
        "y": y[train],
        "ep": ep[train],
        "x_test": x[~train],
        "y_test": y[~train],
        "ep_test": ep[~train],
    }


def _fit(cls, config, p):
    return cls(config).fit(p["x"], p["y"], DT, p["ep"])


@pytest.fixture(scope="module")
def models(problem):
    return {
        "nn_adam": _fit(NeuralNetworkRegressor, NeuralNetworkConfig(**NN_FAST), problem),
        "nn_lbfgs": _fit(
            NeuralNetworkRegressor,
            NeuralNetworkConfig(
                progress=False, optimizer="lbfgs", learning_rate=1.0, max_epochs=30
            ),
            problem,
        ),
        "gp": _fit(GPRegressor, GPRegressorConfig(**GP_FAST), problem),
        "nn_kinematic": _fit(
            NeuralNetworkRegressor,
            NeuralNetworkConfig(**{**NN_FAST, "max_epochs": 20}, features="kinematic"),
            problem,
        ),
        "gp_kinematic": _fit(
            GPRegressor,
            GPRegressorConfig(
                progress=False, max_train_points=150, training_iterations=20, features="kinematic"
            ),
            problem,
        ),
    }


def _rmse(a, b):
    return float((a - b).pow(2).mean().sqrt())


@pytest.mark.parametrize(("name", "ratio"), [("nn_adam", 0.25), ("nn_lbfgs", 0.25), ("gp", 0.1)])
def test_learns_smooth_function_on_held_out_episode(models, problem, name, ratio):
    trivial = _rmse(problem["y_test"], problem["y"].mean(dim=0))
    pred = models[name].predict(problem["x_test"], DT, problem["ep_test"])
    assert pred.shape == problem["y_test"].shape and pred.dtype == torch.float64
    assert _rmse(problem["y_test"], pred) < ratio * trivial


def test_baselines_beat_mean_on_coupled_limb_benchmark():
    train, test = make_coupled_limb_benchmark(
        n_episodes=4, samples_per_episode=400, dt=0.025
    ).split()
    trivial = _rmse(test.y, train.y.mean(dim=0))
    for model in (
        GPRegressor(GPRegressorConfig(**GP_FAST)),
        NeuralNetworkRegressor(
            NeuralNetworkConfig(progress=False, optimizer="lbfgs", learning_rate=1.0, max_epochs=30)
        ),
    ):
        model.fit(train.x, train.y, train.dt, train.episode_index)
        assert _rmse(test.y, model.predict(test.x, test.dt, test.episode_index)) < 0.85 * trivial


# --- GP posterior mean weights -------------------------------------------------------------


def test_gp_weights_equal_gpytorch_posterior_mean(models, problem):
    gp = models["gp"]
    model, likelihood = gp.gpytorch_fit_
    z = gp._scale(problem["x_test"])
    with torch.no_grad(), gpytorch.settings.max_cholesky_size(10**6):
        reference = model(z.expand(3, *z.shape)).mean.T  # (B, p), standardised
    ours = gp.predict(problem["x_test"], DT)
    expected = gp.target_mean + gp.target_std * reference
    assert (ours - expected).abs().max() < 1e-6


def test_rbf_kernel_equals_gpytorch_kernel(models, problem):
    gp = models["gp"]
    model, _ = gp.gpytorch_fit_
    a, b = gp._scale(problem["x_test"][:40]), gp.train_inputs[:30]
    with torch.no_grad():
        reference = model.covar_module(a.expand(3, *a.shape), b.expand(3, *b.shape)).to_dense()
    ours = rbf_kernel(a, b, gp.lengthscale, gp.outputscale)
    torch.testing.assert_close(ours, reference, rtol=1e-10, atol=1e-12)


def test_gp_posterior_mean_numpy_closed_form(models, problem):
    gp = models["gp"]
    model, _ = gp.gpytorch_fit_
    u, y = gp.train_inputs.numpy(), model.train_targets.numpy()  # (m, d), (p, m)
    q = gp._scale(problem["x_test"][:50]).numpy()
    for k in range(3):
        ell, s2, c = gp.lengthscale[k].numpy(), float(gp.outputscale[k]), float(gp.constant[k])
        gram = s2 * np.exp(-0.5 * (((u[:, None, :] - u[None, :, :]) / ell) ** 2).sum(-1))
        cross = s2 * np.exp(-0.5 * (((q[:, None, :] - u[None, :, :]) / ell) ** 2).sum(-1))
        mean = c + cross @ np.linalg.solve(gram + float(gp.noise[k]) * np.eye(len(u)), y[k] - c)
        np.testing.assert_allclose(gp.alpha[k].numpy() @ cross.T, mean - c, rtol=1e-7, atol=1e-9)
        expected = float(gp.target_mean[k]) + float(gp.target_std[k]) * mean
        np.testing.assert_allclose(
            gp.predict(problem["x_test"][:50], DT)[:, k].numpy(), expected, rtol=1e-7, atol=1e-9
        )


def test_gp_posterior_mean_is_torchscript(models, problem):
    gp = models["gp"]
    z = gp._scale(problem["x_test"])
    args = (gp.train_inputs, gp.lengthscale, gp.outputscale, gp.constant, gp.alpha)
    scripted = torch.jit.script(rbf_posterior_mean)
    torch.testing.assert_close(scripted(z, *args), rbf_posterior_mean(z, *args), rtol=0, atol=0)


def test_gp_training_subset(problem):
    gp = GPRegressor(
        GPRegressorConfig(progress=False, max_train_points=120, training_iterations=5)
    ).fit(problem["x"], problem["y"], DT)
    scaled = gp._scale(problem["x"])
    assert gp.train_inputs.shape == (120, 3) and gp.alpha.shape == (3, 120)
    distance = torch.cdist(gp.train_inputs, scaled, compute_mode="donot_use_mm_for_euclid_dist")
    matches = distance < 1e-9
    assert (matches.sum(dim=1) == 1).all() and matches.any(dim=0).sum() == 120  # distinct rows


def test_gp_batched_prediction_equals_one_batch(models, problem):
    gp = models["gp"]
    one = gp.predict(problem["x_test"], DT)
    gp.config.predict_batch_size = 7
    try:
        torch.testing.assert_close(gp.predict(problem["x_test"], DT), one, rtol=0, atol=1e-12)
    finally:
        gp.config.predict_batch_size = 1024


# --- neural network -------------------------------------------------------------------------


def test_nn_architecture(models):
    layers = list(models["nn_adam"].network)
    kinds = [type(layer).__name__ for layer in layers]
    assert kinds == ["Linear", "Tanh", "Linear", "ReLU", "Linear", "Sigmoid"]
    assert [(m.in_features, m.out_features) for m in layers[::2]] == [(3, 40), (40, 20), (20, 3)]


def test_nn_network_is_torchscript(models, problem):
    nn_model = models["nn_adam"]
    z = nn_model._scale(problem["x_test"])
    scripted = torch.jit.script(nn_model.network)
    torch.testing.assert_close(scripted(z), nn_model.network(z), rtol=0, atol=0)


def test_nn_xavier_initialisation(problem):
    cfg = NeuralNetworkConfig(
        progress=False, max_epochs=1, learning_rate=1e-12, validation_fraction=0.0
    )
    net = _fit(NeuralNetworkRegressor, cfg, problem).network  # 1e-12 steps: weights = init
    for layer in net[::2]:
        fan_in, fan_out = layer.in_features, layer.out_features
        bound = math.sqrt(6.0 / (fan_in + fan_out))  # Glorot & Bengio uniform
        assert layer.weight.abs().max() <= bound
        assert float(layer.weight.detach().var()) == pytest.approx(bound**2 / 3, rel=0.35)
        assert layer.bias.abs().max() < 1e-9


def test_nn_output_stays_in_logsig_range(models, problem):
    nn_model = models["nn_adam"]
    y = problem["y"].numpy()
    lo, hi = nn_model.config.target_range
    span = y.max(0) - y.min(0)
    far = nn_model.predict(torch.randn(500, 3, dtype=torch.float64) * 100, DT).numpy()
    assert (far >= y.min(0) - lo * span / (hi - lo) - 1e-12).all()
    assert (far <= y.max(0) + (1 - hi) * span / (hi - lo) + 1e-12).all()


def test_nn_early_stopping_restores_best_weights(problem):
    cfg = NeuralNetworkConfig(
        progress=False, max_epochs=400, patience=5, learning_rate=3e-2, batch_size=32
    )
    model = _fit(NeuralNetworkRegressor, cfg, problem)
    history = model.history_
    assert len(history["val_loss"]) < 400  # stopped early
    assert len(history["val_loss"]) == history["best_epoch"] + 1 + cfg.patience
    _, val = validation_split(
        problem["ep"], cfg.validation_fraction, torch.Generator().manual_seed(cfg.seed)
    )
    lo, hi = cfg.target_range

    def scaled(v):
        return lo + (hi - lo) * (v - model.target_min) / model.target_span

    pred = model.predict(problem["x"][val], DT)
    val_loss = float((scaled(pred) - scaled(problem["y"][val])).pow(2).mean())
    assert val_loss == pytest.approx(min(history["val_loss"]), rel=1e-9)


def test_validation_split_by_episode_or_tail():
    g = torch.Generator().manual_seed(0)
    ep = torch.arange(5).repeat_interleave(10)
    train, val = validation_split(ep, 0.2, g)
    assert torch.unique(ep[val]).numel() == 1 and val.numel() == 10  # one whole episode
    assert sorted(torch.cat([train, val]).tolist()) == list(range(50))
    train, val = validation_split(torch.arange(2).repeat_interleave(10), 0.25, g)
    assert val.tolist() == [7, 8, 9, 17, 18, 19]  # too few episodes: the tail of each
    train, val = validation_split(ep, 0.0, g)
    assert val.numel() == 0 and train.numel() == 50


def test_nn_float32_and_numpy_inputs(problem):
    cfg = NeuralNetworkConfig(**{**NN_FAST, "max_epochs": 3}, dtype="float32")
    model = NeuralNetworkRegressor(cfg).fit(problem["x"].numpy(), problem["y"].numpy(), DT)
    pred = model.predict(problem["x_test"].numpy(), DT)
    assert pred.dtype == torch.float32 and model.network[0].weight.dtype == torch.float32
    torch.testing.assert_close(model.predict(problem["x_test"], DT), pred, rtol=0, atol=0)


@pytest.mark.parametrize("cls", [NeuralNetworkRegressor, GPRegressor])
def test_fit_seeded_deterministic_and_rng_neutral(problem, cls):
    def fit(seed):
        if cls is GPRegressor:
            cfg = GPRegressorConfig(
                progress=False, max_train_points=100, training_iterations=10, seed=seed
            )
        else:
            cfg = NeuralNetworkConfig(**{**NN_FAST, "max_epochs": 5}, seed=seed)
        return _fit(cls, cfg, problem).predict(problem["x_test"], DT)

    rng_state = torch.get_rng_state()
    first = fit(0)
    assert torch.equal(rng_state, torch.get_rng_state())  # the caller's RNG is left alone
    assert torch.equal(first, fit(0))
    assert not torch.allclose(first, fit(1))


# --- kinematic features and streaming -------------------------------------------------------


def test_backward_difference_matches_loop():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(23, 2))
    ep = np.repeat([4, 1, 7], [10, 1, 12])  # ids unsorted, one single-sample episode
    v, a = backward_difference(torch.from_numpy(x), 0.1, torch.from_numpy(ep))
    v_ref, a_ref = np.zeros_like(x), np.zeros_like(x)
    for i in range(23):
        if i >= 1 and ep[i - 1] == ep[i]:
            v_ref[i] = (x[i] - x[i - 1]) / 0.1
            if i >= 2 and ep[i - 2] == ep[i]:
                a_ref[i] = (v_ref[i] - v_ref[i - 1]) / 0.1
    np.testing.assert_allclose(v.numpy(), v_ref, rtol=1e-12)
    np.testing.assert_allclose(a.numpy(), a_ref, rtol=1e-12)


def test_backward_difference_step_scripts_and_matches_batch():
    x = torch.randn(30, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    v_ref, a_ref = backward_difference(x, 0.01, torch.zeros(30, dtype=torch.int64))
    step = torch.jit.script(backward_difference_step)
    x_prev, v_prev, count = (
        torch.zeros(1, 3, dtype=x.dtype),
        torch.zeros(1, 3, dtype=x.dtype),
        torch.zeros(1, dtype=torch.int64),
    )
    for t in range(30):
        v, a, count = step(x[t : t + 1], x_prev, v_prev, count, 0.01)
        torch.testing.assert_close(v[0], v_ref[t], rtol=1e-12, atol=1e-9)
        torch.testing.assert_close(a[0], a_ref[t], rtol=1e-12, atol=1e-6)
        x_prev, v_prev = x[t : t + 1], v


@pytest.mark.parametrize("name", ["nn_adam", "gp", "nn_kinematic", "gp_kinematic"])
def test_step_equals_predict(models, name):
    x, _, ep = smooth_problem(n_episodes=2, length=40, seed=9)
    model = models[name]
    batch = model.predict(x, DT, ep).reshape(2, 40, 3)
    streams = x.reshape(2, 40, 3)
    state = model.init_state(2)
    assert (state == {}) == (model.config.features == "position")
    for t in range(40):
        y_t, state = model.step(streams[:, t], state)
        torch.testing.assert_close(y_t, batch[:, t], rtol=1e-9, atol=1e-9)


def test_kinematic_features_use_derivatives(models, problem):
    model = models["gp_kinematic"]
    assert model.feature_mean.shape == (9,) and model.lengthscale.shape == (3, 9)
    x = problem["x_test"]
    shifted = model.predict(x, DT * 2, problem["ep_test"])  # other dt: other v and a
    assert not torch.allclose(shifted, model.predict(x, DT, problem["ep_test"]))


# --- checkpoints ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["nn_adam", "nn_lbfgs", "gp", "nn_kinematic", "gp_kinematic"])
def test_save_load_round_trip(models, problem, tmp_path, name):
    model = models[name]
    path = model.save(tmp_path / name)
    assert sorted(p.name for p in path.iterdir()) == ["config.json", "model.safetensors"]
    loaded = type(model).load(path)
    assert loaded.config == model.config
    assert (loaded.n_inputs, loaded.n_outputs, loaded.dt) == (3, 3, DT)
    x, ep = problem["x_test"], problem["ep_test"]
    assert torch.equal(loaded.predict(x, DT, ep), model.predict(x, DT, ep))
    y_a, _ = loaded.step(x[:2], loaded.init_state(2))
    y_b, _ = model.step(x[:2], model.init_state(2))
    assert torch.equal(y_a, y_b)


def test_load_wrong_model_kind(models, tmp_path):
    path = models["nn_adam"].save(tmp_path / "nn")
    with pytest.raises(
        CheckpointError, match="holds a 'neural_network' model, expected 'gp_regression'"
    ):
        GPRegressor.load(path)


def test_load_invalid_config(models, tmp_path):
    path = models["nn_adam"].save(tmp_path / "nn")
    header = json.loads((path / "config.json").read_text())
    header["config"]["optimizer"] = "sgd"
    (path / "config.json").write_text(json.dumps(header))
    with pytest.raises(CheckpointError, match="invalid config.*optimizer must be one of"):
        NeuralNetworkRegressor.load(path)


def test_load_tensor_shape_disagrees_with_config(models, tmp_path):
    path = models["gp"].save(tmp_path / "gp")
    header = json.loads((path / "config.json").read_text())
    header["extra"]["n_train_points"] = 299
    (path / "config.json").write_text(json.dumps(header))
    with pytest.raises(CheckpointError, match=r"has shape \(300, 3\), expected \(299, 3\)"):
        GPRegressor.load(path)


def test_load_missing_tensor(models, tmp_path):
    path = models["gp"].save(tmp_path / "gp")
    kind, config, tensors, extra = load_checkpoint(path)
    del tensors["alpha"]
    save_checkpoint(path, kind, config, tensors, extra)  # consistent files, one tensor short
    with pytest.raises(CheckpointError, match=r"missing tensor\(s\) \['alpha'\]"):
        GPRegressor.load(path)


def test_save_before_fit(tmp_path):
    with pytest.raises(RuntimeError, match="not fitted; call fit"):
        GPRegressor().save(tmp_path / "gp")


# --- input validation -----------------------------------------------------------------------


def _bad(value, row, col):
    out = value.clone()
    out[row, col] = value.new_tensor(float("nan") if col == 0 else float("inf"))
    return out


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda x, y, ep: (_bad(x, 3, 0), y, DT, ep), r"x contains NaN or inf in 1 entries"),
        (lambda x, y, ep: (x, _bad(y, 5, 1), DT, ep), r"y contains NaN or inf .*index \(5, 1\)"),
        (lambda x, y, ep: (x[:, 0], y, DT, ep), r"x must be 2-D \(N, n\), got shape \(750,\)"),
        (lambda x, y, ep: (x, y[None], DT, ep), r"y must be 2-D"),
        (lambda x, y, ep: (x[:0], y[:0], DT, None), r"x must have at least one row"),
        (lambda x, y, ep: (x, y[:-1], DT, ep), r"same number of samples, got 750 and 749"),
        (lambda x, y, ep: (x[:1], y[:1], DT, None), r"at least 2 samples"),
        (
            lambda x, y, ep: (torch.cat([x, x[:, :1] * 0 + 2], 1), y, DT, ep),
            r"x has constant column\(s\) \[3\]",
        ),
        (lambda x, y, ep: (np.array([["a", "b"]] * 3), y[:3], DT, None), r"x must be a numeric"),
        (lambda x, y, ep: (x.to(torch.complex128), y, DT, ep), r"x must hold real numbers"),
        (lambda x, y, ep: (x, y, 0.0, ep), r"dt must be a positive finite number"),
        (lambda x, y, ep: (x, y, float("nan"), ep), r"dt must be a positive finite number"),
        (lambda x, y, ep: (x, y, "fast", ep), r"dt must be a positive number"),
        (lambda x, y, ep: (x, y, DT, ep[:-1]), r"episode_index must have shape \(750,\)"),
        (lambda x, y, ep: (x, y, DT, ep.double()), r"episode_index must hold integers"),
        (lambda x, y, ep: (x, y, DT, ep.flip(0).roll(75)), r"episode_index is not contiguous"),
    ],
)
@pytest.mark.parametrize("cls", [NeuralNetworkRegressor, GPRegressor])
def test_fit_rejects_bad_input(problem, cls, change, message):
    with pytest.raises(ValueError, match=message):
        cls(cls.config_class(progress=False)).fit(
            *change(problem["x"], problem["y"], problem["ep"])
        )


@pytest.mark.parametrize("name", ["nn_adam", "gp"])
def test_predict_and_step_reject_bad_input(models, problem, name):
    model = models[name]
    x = problem["x_test"]
    with pytest.raises(ValueError, match="x has 2 features but the model was fitted with 3"):
        model.predict(x[:, :2], DT)
    with pytest.raises(ValueError, match="x contains NaN or inf"):
        model.predict(_bad(x, 0, 0), DT)
    with pytest.raises(ValueError, match="dt must be"):
        model.predict(x, -1.0)
    with pytest.raises(ValueError, match="x_t has 2 features"):
        model.step(x[:4, :2], model.init_state(4))
    with pytest.raises(ValueError, match="x_t must be 2-D"):
        model.step(x[0], model.init_state(1))
    with pytest.raises(ValueError, match="batch_size must be >= 1"):
        model.init_state(0)


def test_step_rejects_mismatched_state(models, problem):
    model = models["nn_kinematic"]
    with pytest.raises(ValueError, match="state does not match a batch of 4"):
        model.step(problem["x_test"][:4], model.init_state(3))
    with pytest.raises(ValueError, match="state does not match"):
        models["nn_adam"].step(problem["x_test"][:4], model.init_state(4))


@pytest.mark.parametrize("cls", [NeuralNetworkRegressor, GPRegressor])
def test_unfitted_model_refuses(cls):
    model = cls()
    with pytest.raises(RuntimeError, match="is not fitted"):
        model.predict(torch.zeros(3, 3), DT)
    with pytest.raises(RuntimeError, match="is not fitted"):
        model.init_state(1)


@pytest.mark.parametrize(
    ("cls", "kwargs", "message"),
    [
        (
            NeuralNetworkConfig,
            {"features": "velocity"},
            r"features must be one of \['position', 'kinematic'\]",
        ),
        (GPRegressorConfig, {"dtype": "float16"}, r"dtype must be one of \['float32', 'float64'\]"),
        (NeuralNetworkConfig, {"seed": -1}, "seed must be a non-negative int"),
        (
            NeuralNetworkConfig,
            {"optimizer": "sgd"},
            r"optimizer must be one of \['adam', 'lbfgs'\]",
        ),
        (NeuralNetworkConfig, {"target_range": (0.5, 0.5)}, "target_range must satisfy"),
        (NeuralNetworkConfig, {"target_range": (-0.1, 0.9)}, "target_range must satisfy"),
        (NeuralNetworkConfig, {"hidden_sizes": (40,)}, "hidden_sizes must be two positive ints"),
        (NeuralNetworkConfig, {"validation_fraction": 0.5}, "validation_fraction must be in"),
        (NeuralNetworkConfig, {"max_epochs": 0}, "max_epochs must be >= 1"),
        (NeuralNetworkConfig, {"learning_rate": float("nan")}, "learning_rate must be positive"),
        (NeuralNetworkConfig, {"weight_decay": -1.0}, "weight_decay must be >= 0"),
        (GPRegressorConfig, {"max_train_points": 0}, "max_train_points must be >= 1"),
        (GPRegressorConfig, {"learning_rate": 0.0}, "learning_rate must be positive"),
        (GPRegressorConfig, {"min_noise": 0.0}, "min_noise must be positive"),
    ],
)
def test_config_validation(cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        cls(**kwargs)


def test_model_rejects_other_config_type():
    with pytest.raises(ValueError, match="config must be a GPRegressorConfig"):
        GPRegressor(NeuralNetworkConfig())


def test_sparse_gp_with_every_point_inducing_is_the_exact_gp():
    """Z = X: the collapsed bound is the exact log marginal likelihood and the posterior mean
    the exact one (closed form, same hyperparameters)."""
    from torch_it2pf.baselines._sparse_gp import _factors
    from torch_it2pf.constraints import inverse_softplus

    generator = torch.Generator().manual_seed(3)
    u = torch.randn(60, 2, generator=generator, dtype=torch.float64)
    y = torch.stack([torch.sin(u[:, 0]), u[:, 1] ** 2], 1)
    y = y + 0.05 * torch.randn(y.shape, generator=generator, dtype=torch.float64)
    raw = {
        "lengthscale": inverse_softplus(
            torch.tensor([[0.8, 1.3], [1.1, 0.6]], dtype=torch.float64)
        ),
        "outputscale": inverse_softplus(torch.tensor([1.2, 0.7], dtype=torch.float64)),
        "noise": inverse_softplus(torch.tensor([0.01, 0.02], dtype=torch.float64)),
        "constant": torch.tensor([0.1, -0.2], dtype=torch.float64),
    }
    loss, weights = _factors(u, y, u, raw, 1e-4, jitter=0.0)
    noise = weights["noise"]
    gram = rbf_kernel(u, u, weights["lengthscale"], weights["outputscale"]) + torch.diag_embed(
        noise.unsqueeze(-1).expand(-1, 60)
    )
    residual = y.T - raw["constant"].unsqueeze(-1)
    alpha = torch.linalg.solve(gram, residual.unsqueeze(-1)).squeeze(-1)
    exact = (
        -0.5 * (residual * alpha).sum(-1) - 0.5 * torch.logdet(gram) - 30 * math.log(2 * math.pi)
    ) / 60
    torch.testing.assert_close(loss, -exact.sum(), rtol=1e-9, atol=1e-9)
    # K_ZZ alone is ill-conditioned here: compare the posterior means, not the weights
    query = torch.randn(20, 2, generator=generator, dtype=torch.float64)
    ours = rbf_posterior_mean(
        query, u, weights["lengthscale"], weights["outputscale"], raw["constant"], weights["alpha"]
    )
    reference = rbf_posterior_mean(
        query, u, weights["lengthscale"], weights["outputscale"], raw["constant"], alpha
    )
    torch.testing.assert_close(ours, reference, rtol=0, atol=1e-7)


def test_sparse_gp_regression_fits_saves_and_predicts(problem, tmp_path):
    config = GPRegressorConfig(
        progress=False,
        method="sparse",
        inducing_points=40,
        max_train_points=200,
        training_iterations=30,
    )
    gp = GPRegressor(config).fit(problem["x"], problem["y"], DT, problem["ep"])
    assert gp.train_inputs.shape == (40, 3) and gp.alpha.shape == (3, 40)
    pred = gp.predict(problem["x_test"], DT, problem["ep_test"])
    baseline = _rmse(problem["y_test"], problem["y"].mean(0).expand_as(problem["y_test"]))
    assert _rmse(pred, problem["y_test"]) < 0.3 * baseline
    gp.save(tmp_path / "sparse")
    loaded = GPRegressor.load(tmp_path / "sparse")
    torch.testing.assert_close(
        loaded.predict(problem["x_test"], DT, problem["ep_test"]), pred, rtol=0, atol=0
    )
    with pytest.raises(ValueError, match="unknown GP regression method 'svgp'; valid: exact"):
        GPRegressorConfig(method="svgp")
