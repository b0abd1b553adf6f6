"""The cross-operator recipe's MuJoCo splits: episodes recorded per operator profile."""

import json

import numpy as np
import pytest

from torch_it2pf.data import recording
from torch_it2pf.training.cross_operator import load_split, run_cross_operator

SPLIT = {
    "kind": "mujoco",
    "task": "ball",
    "input": "observation.leader_ee[x,y,z]",
    "output": "observation.follower_ee[x,y,z]",
    "train": {"profile": "brisk", "episodes": 1, "seed": 5},
    "test": {"profile": "nominal", "episodes": 1, "seed": 6},
}


def test_mujoco_split_is_the_recorded_profiles(tmp_path):
    train, test, dt = load_split(SPLIT)
    assert dt == pytest.approx(0.01)
    x, y, episode = train
    columns, index, _, stats = recording.record_columns("ball", "brisk", seed=5)
    np.testing.assert_array_equal(x, columns["observation.leader_ee"].astype(np.float64))
    np.testing.assert_array_equal(y, columns["observation.follower_ee"].astype(np.float64))
    np.testing.assert_array_equal(episode, index)
    assert stats[0].success
    assert len(train[0]) < 0.85 * len(test[0])  # the brisk operator is faster
    recipe = {
        "experiment": "tiny",
        "output_dir": str(tmp_path / "out"),
        "splits": {"ball brisk -> nominal": SPLIT},
        "models": {
            "Neural network": {"name": "neural_network", "max_epochs": 3, "progress": False},
            "GP-IT2PFL": {
                "name": "gp_it2pfl",
                "n_rules": 2,
                "gp_observations": 32,
                "gp_iterations": 5,
            },
        },
    }
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    result = run_cross_operator(path, log=lambda _: None)
    row = result["splits"]["ball brisk -> nominal"]
    assert row["n_train"] == len(train[0]) and row["n_test"] == len(test[0])
    assert set(row["rmse"]) == {"training mean", "Neural network", "GP-IT2PFL"}
    mean_loses = row["rmse"]["GP-IT2PFL"] > row["rmse"]["training mean"]
    assert result["summary"]["worse_than_mean_by_model"]["GP-IT2PFL"] == int(mean_loses)

    # an ablation recipe that scores the same splits, named by file, with other models
    gp = recipe["models"]["GP-IT2PFL"]
    ablation = {
        "experiment": "tiny ablation",
        "output_dir": str(tmp_path / "ablation"),
        "splits": str(path),
        "models": {"GP-IT2PFL": gp, "fallback": {**gp, "fallback_quantile": 0.95}},
    }
    ablation_path = tmp_path / "ablation.json"
    ablation_path.write_text(json.dumps(ablation))
    again = run_cross_operator(ablation_path, log=lambda _: None)
    scores = again["splits"]["ball brisk -> nominal"]["rmse"]
    assert scores["GP-IT2PFL"] == row["rmse"]["GP-IT2PFL"]
    assert set(again["summary"]["worse_than_mean_by_model"]) == {"GP-IT2PFL", "fallback"}
    assert "geomean_ratio_vs_nn" not in again["summary"]
    assert str(ablation_path) in (tmp_path / "ablation" / "results.md").read_text()


def test_mujoco_split_refuses_failed_episodes(monkeypatch):
    real = recording.record_columns

    def failing(*args, **kwargs):
        columns, index, features, stats = real(*args, **kwargs)
        return columns, index, features, [type(s)(s.frames, False, 0.0, 0.0) for s in stats]

    monkeypatch.setattr(recording, "record_columns", failing)
    spec = dict(SPLIT, train=dict(SPLIT["train"]))
    with pytest.raises(ValueError, match=r"ball profile 'brisk' seed 5: episodes \[0\] did not"):
        load_split(spec)
    with pytest.raises(ValueError, match="valid: synthetic, lerobot, mujoco"):
        load_split(dict(SPLIT, kind="bag"))
