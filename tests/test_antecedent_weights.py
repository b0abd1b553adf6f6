"""Antecedent weights (``GPIT2PFLConfig.antecedent_weights``): the rules see ``w * z``, the
consequents ``z``. Checked against eq 6 written out in NumPy, against FCM run by hand on the
weighted positions, and through the export, a checkpoint and the streaming predictor."""

import numpy as np
import pytest
import torch

from torch_it2pf.assist.frames_study import _leader_only_model
from torch_it2pf.assist.predictor import StreamingPredictor
from torch_it2pf.clustering import fuzzy_c_means
from torch_it2pf.export import export_model
from torch_it2pf.export.exported_program import export_program, load_program
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.synthetic import make_coupled_limb_benchmark
from torch_it2pf.training.config import TrainConfig
from torch_it2pf.training.overrides import build_config
from torch_it2pf.training.trainer import weights_by_name

WEIGHTS = (1.0, 0.0, 3.0)


@pytest.fixture(scope="module")
def data():
    return make_coupled_limb_benchmark(n_episodes=4, samples_per_episode=300, seed=2)


def _fit(data, **overrides):
    train, _ = data.split(test_episodes=[3])
    config = GPIT2PFLConfig(n_rules=5, gp_observations=64, gp_iterations=20, **overrides)
    return GPIT2PFL(config).fit(train.x, train.y, data.dt, train.episode_index)


@pytest.fixture(scope="module")
def weighted(data):
    return _fit(data, antecedent_weights=WEIGHTS)


def _eq6(z: np.ndarray, centers: np.ndarray, chi: float) -> np.ndarray:
    """FCM grades of eq 6, ``w_j = 1 / sum_k (d_j / d_k)^(2 / (chi - 1))``, by loops."""
    d = np.sqrt(((z[:, None, :] - centers[None]) ** 2).sum(-1))
    out = np.empty_like(d)
    for j in range(centers.shape[0]):
        out[:, j] = 1.0 / ((d[:, j : j + 1] / d) ** (2.0 / (chi - 1.0))).sum(-1)
    return out


def test_unit_weights_are_the_unweighted_model_bit_for_bit(data):
    _, test = data.split(test_episodes=[3])
    plain, ones = _fit(data), _fit(data, antecedent_weights=(1.0, 1.0, 1.0))
    with torch.no_grad():
        a = plain.predict(test.x, data.dt, test.episode_index)
        b = ones.predict(test.x, data.dt, test.episode_index)
    torch.testing.assert_close(a, b, atol=0, rtol=0)


def test_rules_are_fcm_of_the_weighted_positions(data, weighted):
    train, test = data.split(test_episodes=[3])
    w = torch.tensor(WEIGHTS, dtype=torch.float64)
    kin = weighted.features(train.x, data.dt, train.episode_index)
    cfg = weighted.config
    by_hand = fuzzy_c_means(kin.position * w, 5, chi=cfg.chi, tol=cfg.fcm_tol, seed=cfg.seed)
    torch.testing.assert_close(weighted.membership.centers, by_hand.centers, atol=0, rtol=0)
    # the weight-0 input does not place the rules at all
    assert float(weighted.membership.centers[:, 1].abs().max()) == 0.0
    kin = weighted.features(test.x, data.dt, test.episode_index)
    expected = _eq6((kin.position * w).numpy(), weighted.membership.centers.numpy(), cfg.chi)
    with torch.no_grad():
        grades = weighted.grades(kin.position)
    np.testing.assert_allclose(grades.numpy(), expected, atol=1e-12)
    # the grades are the type-1 part of the interval the inference module computes
    with torch.no_grad():
        core_grades = weighted.inference()._grades(kin.position)[0]
    np.testing.assert_allclose(core_grades.numpy(), expected, atol=1e-12)


def test_a_weight_zero_input_moves_the_consequents_but_not_the_firing(data, weighted):
    _, test = data.split(test_episodes=[3])
    kin = weighted.features(test.x, data.dt, test.episode_index)
    shifted = kin._replace(position=kin.position + torch.tensor([0.0, 0.3, 0.0]))
    with torch.no_grad():
        base, moved = weighted.infer(kin), weighted.infer(shifted)
    torch.testing.assert_close(moved.firing_lower, base.firing_lower, atol=0, rtol=0)
    torch.testing.assert_close(moved.firing_upper, base.firing_upper, atol=0, rtol=0)
    assert float((moved.y - base.y).abs().max()) > 1e-4  # the input still enters Z_i


def test_export_checkpoint_and_predictor_keep_the_weights(data, weighted, tmp_path):
    _, test = data.split(test_episodes=[3])
    with torch.no_grad():
        eager = weighted.predict(test.x, data.dt, test.episode_index)
    module = export_model(weighted, tmp_path / "m.pt")
    with torch.no_grad():
        scripted = module(test.x.unsqueeze(0)).squeeze(0)
    torch.testing.assert_close(scripted, eager, atol=1e-10, rtol=0)
    weighted.save(tmp_path / "ckpt")
    loaded = GPIT2PFL.load(tmp_path / "ckpt")
    assert loaded.config.antecedent_weights == WEIGHTS
    with torch.no_grad():
        torch.testing.assert_close(
            loaded.predict(test.x, data.dt, test.episode_index), eager, atol=0, rtol=0
        )
    export_program(weighted, tmp_path / "step.pt2", low_rank=False)
    program = load_program(tmp_path / "step.pt2")
    state, steps = program.init_state(1), []
    for row in test.x[:20]:
        y_t, state = program.step(row.unsqueeze(0), state)
        steps.append(y_t[0])
    torch.testing.assert_close(torch.stack(steps), eager[:20], atol=1e-10, rtol=0)
    # the monitor's grade-weighted distance is measured in the rules' space, eager and exported
    scores = []
    for source in (weighted, module, program):
        predictor = StreamingPredictor(source)
        predictor.reset()
        scores.append([predictor.step(row.numpy()).distance for row in test.x[:20]])
    np.testing.assert_allclose(scores[0], scores[1], atol=1e-9)
    np.testing.assert_allclose(scores[0], scores[2], atol=1e-9)
    w = torch.tensor(WEIGHTS, dtype=torch.float64)
    with torch.no_grad():
        z = (test.x[0] - weighted.input_scaler.mean) / weighted.input_scaler.std * w
        grades = weighted.membership.prior(z.unsqueeze(0))[0]
        by_hand = (grades * (z - weighted.membership.centers).norm(dim=-1)).sum()
    assert scores[0][0] == pytest.approx(float(by_hand), abs=1e-9)


@pytest.mark.parametrize(
    "weights, match",
    [
        ((1.0, -1.0, 1.0), "finite and >= 0"),
        ((1.0, float("nan"), 1.0), "finite and >= 0"),
        ((0.0, 0.0, 0.0), "all 0"),
        ("1,1,1", "list of numbers"),
        ((), "finite and >= 0"),
    ],
)
def test_bad_weights_are_refused(weights, match):
    with pytest.raises(ValueError, match=match):
        GPIT2PFLConfig(antecedent_weights=weights)


def test_a_weight_count_that_does_not_match_the_inputs_is_refused(data):
    with pytest.raises(ValueError, match="antecedent_weights has 2 entries for 3 inputs"):
        _fit(data, antecedent_weights=(1.0, 1.0))


def test_config_round_trips_the_weights():
    config = GPIT2PFLConfig(antecedent_weights=[1, 0, 2.5])
    assert config.antecedent_weights == (1.0, 0.0, 2.5)
    again = GPIT2PFLConfig.from_dict(config.to_dict())
    assert again == config
    assert GPIT2PFLConfig.paper().antecedent_weights is None


def test_weights_by_input_name_resolve_in_input_order():
    names = ["leader_x", "leader_roll", "clock.wait.seconds"]
    assert weights_by_name({"clock.wait.seconds": 3, "leader_roll": 0}, names) == [1.0, 0, 3]
    with pytest.raises(ValueError, match=r"names \['roll'\], not input columns"):
        weights_by_name({"roll": 0}, names)
    with pytest.raises(ValueError, match="name several input columns"):
        weights_by_name({"x": 0}, ["x", "y", "x"])


def _train_config(weights: object) -> TrainConfig:
    model = {"name": "gp_it2pfl", "antecedent_weights": weights}
    data = {"dataset": {"root": "d"}, "input": ["a"], "output": ["b"], "model": model}
    return build_config(TrainConfig, data)


@pytest.mark.parametrize("given", [{"leader_roll": 0}, '{"leader_roll": 0}'])
def test_train_config_takes_weights_by_name(given):
    assert _train_config(given).model.params["antecedent_weights"] == {"leader_roll": 0.0}
    with pytest.raises(ValueError, match="antecedent_weights.leader_roll must be float"):
        _train_config({"leader_roll": "a"})


def test_leader_only_driver_keeps_the_weights_of_the_columns_it_keeps():
    model = {"name": "gp_it2pfl", "antecedent_weights": {"leader_roll": 0, "clock.wait.seconds": 3}}
    leader = _leader_only_model(model, ["action[leader_x,leader_roll]"])
    assert leader == {"name": "gp_it2pfl", "antecedent_weights": {"leader_roll": 0}}
    assert _leader_only_model({"name": "gp_it2pfl", "antecedent_weights": [1, 3]}, []) == {
        "name": "gp_it2pfl"
    }
