"""Model selection inside the training part (training/selection.py) and the cross-operator
recipe (training/cross_operator.py)."""

import json

import numpy as np
import pytest
from _context import with_episode_constant_column

from torch_it2pf.data.splits import split_dataset
from torch_it2pf.training import evaluation, selection
from torch_it2pf.training.config import DataConfig, DatasetConfig, ModelConfig
from torch_it2pf.training.cross_operator import run_cross_operator, summarise
from torch_it2pf.training.prepared import prepare_data

SMALL = {"gp_observations": 32, "gp_iterations": 5}


@pytest.fixture(scope="module")
def data():
    config = DataConfig(
        dataset=DatasetConfig("datasets/hand_foot_ball"),
        input="observation.leader_ee[x,y,z]",
        output="observation.follower_ee[x,y,z]",
    )
    prepared = prepare_data(config)
    split = split_dataset(
        prepared.source.episodes,
        prepared.fps,
        train_episodes=[0, 1, 2],
        val_episodes=[3],
        test_episodes=[4],
    )
    return prepared.with_split(split)


def test_selection_never_reads_the_validation_or_test_part(data, monkeypatch):
    """An instrumented run: every fit and every score sees training episodes only."""
    fitted, scored = [], []
    real_fit, real_metrics = selection._fit, evaluation.part_metrics

    def fit(spec, fold_data):
        fitted.append(
            {s.episode for s in fold_data.split.train} | {s.episode for s in fold_data.split.val}
        )
        return real_fit(spec, fold_data)

    def metrics(model, part, dt, names):
        scored.append({s.episode for s in part.segments})
        return real_metrics(model, part, dt, names)

    monkeypatch.setattr(selection, "_fit", fit)
    monkeypatch.setattr(selection, "part_metrics", metrics)
    config = selection.SelectConfig({"two rules": {"n_rules": 2}, "three rules": {"n_rules": 3}})
    chosen, report = selection.select_model(
        ModelConfig("gp_it2pfl", SMALL), data, config, log=lambda _: None
    )
    assert len(fitted) == len(scored) == 6  # 2 candidates x 3 leave-one-episode-out folds
    assert set().union(*fitted, *scored) == {0, 1, 2}
    assert all(len(s) == 1 for s in scored) and {e for s in scored for e in s} == {0, 1, 2}
    best = min(report["scores"], key=lambda k: report["scores"][k]["geomean_rmse"])
    assert report["chosen"] == best
    assert chosen.params["n_rules"] == config.candidates[best]["n_rules"]
    assert chosen.params["gp_observations"] == 32


def test_selection_keeps_the_lower_validation_error_and_caps_the_folds(data):
    config = selection.SelectConfig(
        {"linear": {"regressor": "linear", "n_rules": 1}, "polynomial": {"n_rules": 3}}, folds=2
    )
    _, report = selection.select_model(
        ModelConfig("gp_it2pfl", SMALL), data, config, log=lambda _: None
    )
    scores = report["scores"]
    assert len(scores["linear"]["fold_rmse"]) == 2
    assert report["chosen"] == min(scores, key=lambda k: scores[k]["geomean_rmse"])


def test_selection_skips_a_fold_whose_training_rows_hold_a_constant_input(data):
    """Episodes 0 and 1 share the column's value, so the fold trained on them cannot be fitted;
    the other two folds score every candidate, and the skipped fold is logged and reported."""
    shared = with_episode_constant_column(data, {0: 1.0, 1: 1.0, 2: 2.0})
    config = selection.SelectConfig({"two rules": {"n_rules": 2}, "three rules": {"n_rules": 3}})
    messages = []
    _, report = selection.select_model(
        ModelConfig("gp_it2pfl", SMALL), shared, config, log=messages.append
    )
    assert report["skipped_folds"] == ["split by episode: train [0, 1], val [2]"]
    assert len(report["folds"]) == 2
    assert all(len(s["fold_rmse"]) == 2 for s in report["scores"].values())
    name = shared.input_names[0]
    assert any("skipping fold" in m and name in m for m in messages)


def test_selection_names_the_column_when_every_fold_is_constant(data):
    constant = with_episode_constant_column(data, {0: 1.0, 1: 1.0, 2: 1.0})
    config = selection.SelectConfig({"two rules": {"n_rules": 2}})
    with pytest.raises(ValueError, match=r"constant in the training rows of every validation fold"):
        selection.select_model(
            ModelConfig("gp_it2pfl", SMALL), constant, config, log=lambda _: None
        )


def test_select_config_rejects_bad_values():
    with pytest.raises(ValueError, match="folds"):
        selection.SelectConfig({"a": {}}, folds=0)
    with pytest.raises(ValueError, match="dicts"):
        selection.SelectConfig({"a": 3})


def test_cross_operator_recipe_summary(tmp_path):
    recipe = {
        "experiment": "small cross-operator check",
        "output_dir": str(tmp_path),
        "splits": {
            "nominal -> brisk": {
                "kind": "synthetic",
                "train": {"profile": "nominal", "episodes": 2, "samples": 300, "seed": 1},
                "test": {"profile": "brisk", "episodes": 1, "samples": 300, "seed": 2},
            },
            "aloha right -> left": {
                "kind": "lerobot",
                "root": "datasets/aloha_sim_insertion",
                "input": "observation.ee_right",
                "output": "observation.ee_left",
                "train_episodes": [0],
                "test_episodes": [1],
            },
        },
        "models": {
            "Neural network": {"name": "neural_network", "max_epochs": 30, "progress": False},
            "GP-IT2PFL": {"name": "gp_it2pfl", **SMALL},
            "type-1 PFL": {"name": "type1_pfl"},
        },
    }
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    results = run_cross_operator(path, log=lambda _: None)
    written = json.loads((tmp_path / "results.json").read_text())
    assert written["summary"] == results["summary"]
    rows = results["splits"]
    ratio = np.exp(
        np.mean(
            [np.log(r["rmse"]["GP-IT2PFL"] / r["rmse"]["Neural network"]) for r in rows.values()]
        )
    )
    assert results["summary"]["geomean_ratio_vs_nn"] == pytest.approx(ratio, rel=1e-12)
    assert results["summary"]["worse_than_mean"] == sum(
        r["rmse"]["GP-IT2PFL"] > r["rmse"]["training mean"] for r in rows.values()
    )
    # the default guards: no prediction leaves the training output range by more than 10 %
    assert results["summary"]["max_output_excess"] <= 0.1 + 1e-9
    assert (tmp_path / "results.md").read_text().startswith("# small cross-operator check")
    assert summarise(rows)["splits"] == 2
