"""Metrics against NumPy closed forms, and the results-table formatter."""

import json

import numpy as np
import pytest
import torch

from torch_it2pf.metrics import (
    mean_axis_rmse,
    mean_fou_width,
    regression_metrics,
    results_json,
    results_table,
    rmse,
    rmse_eq24,
    rmse_per_axis,
)


@pytest.fixture()
def data():
    rng = np.random.default_rng(3)
    y = rng.normal(size=(200, 3))
    scale = np.array([0.1, 0.5, 2.0])  # unequal axis errors separate the two summaries
    return y, y + scale * rng.normal(size=(200, 3))


def test_rmse_per_axis_closed_form(data):
    y, y_hat = data
    expected = np.array(
        [np.sqrt(np.mean([(y[i, k] - y_hat[i, k]) ** 2 for i in range(200)])) for k in range(3)]
    )
    np.testing.assert_allclose(rmse_per_axis(y, y_hat).numpy(), expected, rtol=1e-12)
    np.testing.assert_allclose(rmse(y, y_hat, "per_axis").numpy(), expected, rtol=1e-12)


def test_eq24_and_mean_axis_closed_forms(data):
    y, y_hat = data
    eq24 = np.sqrt(np.mean(np.sum((y - y_hat) ** 2, axis=1)))  # eq 24 as printed
    per_axis = np.sqrt(np.mean((y - y_hat) ** 2, axis=0))
    assert rmse_eq24(y, y_hat) == pytest.approx(eq24, rel=1e-12)
    assert rmse(y, y_hat) == pytest.approx(eq24, rel=1e-12)
    assert mean_axis_rmse(y, y_hat) == pytest.approx(per_axis.mean(), rel=1e-12)
    assert rmse(y, y_hat, "mean_axis") == pytest.approx(per_axis.mean(), rel=1e-12)
    # power-mean inequality, strict for unequal axis errors
    assert mean_axis_rmse(y, y_hat) < rmse_eq24(y, y_hat) / np.sqrt(3)


def test_summaries_coincide_for_equal_axis_errors():
    y = torch.zeros(4, 3)
    y_hat = torch.tensor([[1.0, -1, 1], [-1, 1, -1], [1, 1, 1], [-1, -1, -1]])
    assert mean_axis_rmse(y, y_hat) == pytest.approx(1.0)
    assert rmse_eq24(y, y_hat) == pytest.approx(np.sqrt(3))


def test_torch_and_numpy_inputs_agree(data):
    y, y_hat = data
    assert rmse_eq24(torch.from_numpy(y), torch.from_numpy(y_hat)) == rmse_eq24(y, y_hat)


def test_rmse_input_errors(data):
    y, y_hat = data
    with pytest.raises(ValueError, match=r"reduction must be one of \['eq24', 'mean_axis'"):
        rmse(y, y_hat, "median")
    with pytest.raises(ValueError, match="same shape"):
        rmse_eq24(y, y_hat[:10])
    with pytest.raises(ValueError, match="must be 2-D"):
        rmse_eq24(y[:, 0], y_hat[:, 0])
    bad = y_hat.copy()
    bad[5, 1] = np.nan
    with pytest.raises(
        ValueError,
        match=r"y_pred contains NaN or inf in 1 entries \(first at "
        r"index \(5, 1\)\)",
    ):
        rmse_per_axis(y, bad)


def test_mean_fou_width_closed_form():
    rng = np.random.default_rng(0)
    lower = rng.uniform(0.0, 0.5, size=(50, 4))
    upper = lower + rng.uniform(0.0, 0.5, size=(50, 4))
    assert mean_fou_width(lower, upper) == pytest.approx(np.mean(upper - lower), rel=1e-12)
    assert mean_fou_width(lower, lower) == 0.0


def test_mean_fou_width_rejects_crossed_bounds():
    with pytest.raises(ValueError, match="lower exceeds upper in 1 entries"):
        mean_fou_width([[0.2, 0.6]], [[0.3, 0.5]])


def test_regression_metrics(data):
    y, y_hat = data
    out = regression_metrics(y, y_hat)
    per_axis = rmse_per_axis(y, y_hat)
    assert list(out) == ["rmse_x", "rmse_y", "rmse_z", "mean_axis_rmse", "rmse_eq24"]
    assert out["rmse_z"] == pytest.approx(float(per_axis[2]))
    assert out["rmse_eq24"] == pytest.approx(rmse_eq24(y, y_hat))
    with pytest.raises(ValueError, match="axes names 2 columns, the data has 3"):
        regression_metrics(y, y_hat, axes=("x", "y"))


def test_results_json_splits_vectors_and_serialises():
    rows = {
        "NN": {"rmse": torch.tensor([0.1, 0.2, 0.3]), "mean_axis_rmse": 0.2},
        "GP": {"rmse": np.array([0.4, 0.5, 0.6]), "fou": torch.tensor(0.25)},
    }
    out = results_json(rows)
    assert out == {
        "NN": {
            "rmse_x": pytest.approx(0.1),
            "rmse_y": pytest.approx(0.2),
            "rmse_z": pytest.approx(0.3),
            "mean_axis_rmse": 0.2,
        },
        "GP": {"rmse_x": 0.4, "rmse_y": 0.5, "rmse_z": 0.6, "fou": 0.25},
    }
    assert json.loads(json.dumps(out)) == out
    with pytest.raises(ValueError, match="metric 'rmse' of 'NN' has 2 values"):
        results_json({"NN": {"rmse": [0.1, 0.2]}})


def test_results_table_markdown():
    table = results_table(
        {
            "NN": {"mean_axis_rmse": 0.58081234, "rmse_eq24": 1.0},
            "GP-IT2PFL": {"mean_axis_rmse": 0.074},
        },
        precision=3,
    )
    assert table.splitlines() == [
        "| model | mean_axis_rmse | rmse_eq24 |",
        "|---|---|---|",
        "| NN | 0.581 | 1 |",
        "| GP-IT2PFL | 0.074 | - |",
    ]
