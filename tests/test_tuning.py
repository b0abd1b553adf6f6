"""Gradient tuning of GP-IT2PFL hyperparameters: exact gradients, consistency, shipped-data run."""

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.registry import load_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark
from torch_it2pf.training import (
    TUNABLE,
    DatasetConfig,
    ModelConfig,
    SplitConfig,
    TrainConfig,
    TuneConfig,
    train,
    tune,
    tuning_data,
    tuning_objective,
)
from torch_it2pf.training.tuner import optimize
from torch_it2pf.training.tuning import (
    config_updates,
    hyperparameters,
    refit_consequents,
    tunable_parameters,
    use_soft_reducer,
)

BALL = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"
DT = 0.01


def _small(rls_mode="local", regressor="linear", **overrides):
    """A 2-input, 2-output, 2-rule model on 3 short synthetic episodes (fit 0-1, validate 2)."""
    data = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=60, seed=3)
    x, y, e = data.x.numpy()[:, :2], data.y.numpy()[:, :2], data.episode_index.numpy()
    config = GPIT2PFLConfig(
        **{
            "n_rules": 2,
            "gp_observations": 12,
            "gp_iterations": 5,
            "beta0": 0.9,
            "beta_star": 0.5,
            "rls_delta": 10.0,
            "type_reducer": "soft",
            "temperature": 0.1,
            "regressor": regressor,
            "rls_mode": rls_mode,
            **overrides,
        }
    )
    fit, val = e < 2, e == 2
    model = GPIT2PFL(config).fit(x[fit], y[fit], DT, e[fit])
    parts = (x[fit], y[fit], e[fit]), (x[val], y[val], e[val])
    data = tuning_data(
        model,
        model.features(x[fit], DT, e[fit]),
        y[fit],
        model.features(x[val], DT, e[val]),
        y[val],
    )
    return model, parts, data


@pytest.mark.parametrize("rls_mode", ["local", "global"])
def test_objective_gradients_match_central_differences(rls_mode):
    # The linear regressor keeps Z^T Z well conditioned. The polynomial operator of eq 8-10 has
    # exactly collinear columns (<z, a>_pg = z_g + a_p for d = 2), so the RLS solution, and the
    # objective, carry round-off that central differences amplify beyond any tight tolerance.
    model, _, data = _small(rls_mode)
    params = tunable_parameters(model)
    assert set(params) == set(TUNABLE)
    grads = torch.autograd.grad(tuning_objective(model, data), list(params.values()))
    h = 1e-5
    for (name, param), grad in zip(params.items(), grads, strict=True):
        flat = param.data.view(-1)
        for i in range(flat.numel()):
            old = float(flat[i])
            with torch.no_grad():
                flat[i] = old + h
                plus = float(tuning_objective(model, data))
                flat[i] = old - h
                minus = float(tuning_objective(model, data))
                flat[i] = old
            fd = (plus - minus) / (2 * h)
            assert grad.view(-1)[i].item() == pytest.approx(fd, rel=1e-5, abs=1e-9), (name, i)
        assert grad.abs().max() > 0, f"no gradient reaches {name}"


def test_objective_equals_refit_then_predict():
    model, (fit, val), data = _small(regressor="polynomial")
    objective = float(tuning_objective(model, data))
    refit = refit_consequents(copy.deepcopy(model), model.features(fit[0], DT, fit[2]), fit[1])
    y_hat = refit.predict(val[0], DT, val[2])
    scaled = (y_hat - torch.as_tensor(val[1], dtype=torch.float64)) / model.output_std
    assert objective == pytest.approx(float(scaled.pow(2).mean()), rel=1e-10)
    folds = [data, data._replace(val_y=data.val_y + 0.01)]
    geometric = math.sqrt(objective * float(tuning_objective(model, folds[1])))
    assert float(tuning_objective(model, folds)) == pytest.approx(geometric, rel=1e-12)


def test_refit_with_unchanged_hyperparameters_reproduces_the_fit():
    model, (fit, _), _ = _small(regressor="polynomial")
    refit = refit_consequents(copy.deepcopy(model), model.features(fit[0], DT, fit[2]), fit[1])
    torch.testing.assert_close(refit.rls.H, model.rls.H, rtol=0, atol=1e-12)


def test_soft_reducer_stays_within_its_bound_of_exact():
    model, (_, val), _ = _small(regressor="polynomial", type_reducer="exact", temperature=None)
    exact = model.predict(val[0], DT, val[2])
    use_soft_reducer(model, 1e-3)
    soft = model.predict(val[0], DT, val[2])
    bound = 1e-3 * math.log(model.n_rules + 1) * model.output_std
    assert bool(((soft - exact).abs() <= bound + 1e-12).all())
    assert float((soft - exact).abs().max()) > 0  # the soft reducer is in use


def test_optimize_keeps_the_best_iterate_and_valid_values():
    model, _, data = _small()
    result = optimize(model, data, steps=6, lr=0.2)
    assert len(result["history"]) == 7 and result["best_loss"] == min(result["history"])
    assert result["best_loss"] < result["initial_loss"]
    assert float(tuning_objective(model, data)) == pytest.approx(result["best_loss"], rel=1e-12)
    values = hyperparameters(model)
    assert 0 < values["beta0"] < 1 and values["chi"] > 1 and values["delta"] > 0
    assert min(values["lengthscale"] + values["noise_std"] + values["outputscale"]) > 0


def test_tunable_parameter_errors():
    model, _, _ = _small(type_reducer="exact", temperature=None)
    with pytest.raises(ValueError, match="cannot tune \\['temperature'\\].*soft type reducer"):
        tunable_parameters(model, ["temperature"])
    with pytest.raises(ValueError, match="cannot tune \\['gamma'\\]"):
        tunable_parameters(model, ["chi", "gamma"])
    type1, _, _ = _small(membership="type1")
    assert "alpha" not in tunable_parameters(type1)


def test_the_tunable_table_names_each_raw_parameter_and_its_config_field():
    """Moving a table entry's raw parameter moves the value it names, and the config sync
    writes the new scalar into the named field."""
    model, _, _ = _small()
    fields = set(GPIT2PFLConfig().to_dict())
    for name, entry in TUNABLE.items():
        module = getattr(model, entry.module)
        before = getattr(module, name).detach().clone()
        with torch.no_grad():
            getattr(module, entry.raw).add_(0.3)
        assert not torch.allclose(getattr(module, name), before), name
        assert entry.config_field is None or entry.config_field in fields, name
    updates = config_updates(model)
    assert updates["beta0"] == pytest.approx(float(model.rls.beta0))
    assert updates["rls_delta"] == pytest.approx(float(model.rls.delta))
    assert set(updates) == {e.config_field for e in TUNABLE.values()} - {None}


@pytest.fixture(scope="module")
def ball_tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    base = train(
        TrainConfig(
            dataset=DatasetConfig(str(BALL)),
            input=["observation.leader_ee"],
            output=["observation.follower_ee"],
            split=SplitConfig(),
            model=ModelConfig("gp_it2pfl", {"gp_observations": 64, "gp_iterations": 20}),
            output_dir=str(out / "base"),
            plots=False,
            progress=False,
        ),
        log=lambda _m: None,
    )
    tuned = tune(
        TuneConfig(
            checkpoint=str(base.checkpoint),
            folds=4,
            steps=8,
            max_fit_samples=200,
            output_dir=str(out / "tuned"),
            plots=False,
            progress=False,
        ),
        log=lambda _m: None,
    )
    return base, tuned


def test_tuning_lowers_validation_loss_and_not_test_rmse_on_shipped_data(ball_tuned):
    # Default split of the recorded ball task (seed 0): test episode 2, four validation folds.
    # Other choices of the test episode can go either way (trainers/README.md lists all five).
    base, tuned = ball_tuned
    report = json.loads((tuned.output_dir / "report.json").read_text())
    assert report["best_loss"] < 0.97 * report["initial_loss"]  # measured: 0.0302 -> 0.0285
    assert report["after"]["val"]["mean_axis_rmse"] < report["before"]["val"]["mean_axis_rmse"]
    assert report["before"]["test"]["mean_axis_rmse"] == pytest.approx(
        base.metrics["test"]["mean_axis_rmse"], rel=1e-12
    )
    # measured: test mean axis RMSE 0.01485 -> 0.0139 m
    assert report["after"]["test"]["mean_axis_rmse"] <= report["before"]["test"]["mean_axis_rmse"]
    train = {ep: stop - start for ep, start, stop in base.model.metadata["split"]["train"]}
    expected = [math.ceil((sum(train.values()) - train[val]) / 200) for val in (0, 1, 3, 4)]
    assert len(report["folds"]) == 4 and report["fit_strides"] == expected


def test_tuned_checkpoint_round_trip(ball_tuned):
    _, tuned = ball_tuned
    loaded = load_model(tuned.checkpoint)
    assert loaded.config.type_reducer == "soft"
    assert loaded.config.chi == pytest.approx(float(loaded.membership.chi), rel=1e-12)
    bounds = tuned.model.metadata["input_bounds"]
    x = np.random.default_rng(0).uniform(bounds["lower"], bounds["upper"], size=(200, 3))
    torch.testing.assert_close(
        loaded.predict(x, DT), tuned.model.predict(x, DT), rtol=0, atol=1e-12
    )
    assert loaded.metadata["test_episodes"] == [2]
    assert loaded.metadata["tuned"]["validation_episodes"] == [[0], [1], [3], [4]]


def test_tuning_keeps_the_untuned_model_when_validation_does_not_improve_enough(
    ball_tuned, tmp_path
):
    base, tuned = ball_tuned
    assert json.loads((tuned.output_dir / "report.json").read_text())["kept_tuned"]
    kept = tune(
        TuneConfig(
            checkpoint=str(base.checkpoint),
            folds=2,
            steps=2,
            max_fit_samples=200,
            min_improvement=0.9,
            output_dir=str(tmp_path),
            plots=False,
            progress=False,
        ),
        log=lambda _m: None,
    )
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["kept_tuned"] is False and "kept the untuned model" in report["notes"][-1]
    assert report["after"]["val"] == report["before"]["val"]
    x = base.data.part("test").x
    torch.testing.assert_close(
        load_model(kept.checkpoint).predict(x, DT), base.model.predict(x, DT), rtol=0, atol=0
    )
