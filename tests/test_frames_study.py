"""The frames study's drivers: which config each row is trained from (the fits stubbed out)."""

import json

import pytest

from torch_it2pf.assist import frames_study

BASE = {
    "dataset": {"root": "datasets/hand_foot_block"},
    "input": ["action[leader_x,leader_y,leader_z]", "context.goal[y]"],
    "output": ["action[follower_x,follower_y,follower_z]"],
    "context": {"goal": {"source": "observation.goal_pose[y]", "at": "start"}},
    "model": {"name": "gp_regression"},
}


@pytest.fixture
def fitted(monkeypatch):
    """Every ``_fit`` returns the config it was given, with the folder it would train into."""
    monkeypatch.setattr(frames_study, "_fit", lambda config, out: {**config, "out": out.name})


def test_a_task_config_of_the_models_own_is_used_and_the_others_share_the_settings(
    fitted, tmp_path
):
    (tmp_path / "block.train.json").write_text(json.dumps(BASE))
    own = {**BASE, "input": BASE["input"][:1], "model": {"name": "gp_it2pfl", "n_rules": 32}}
    (tmp_path / "block.gp_it2pfl.train.json").write_text(json.dumps(own))
    rows = {
        label: (model, tracking, used)
        for label, model, tracking, used in frames_study._drivers(
            "block", tmp_path, tmp_path / "work", None, baselines=True
        )
    }
    assert list(rows) == [
        "reference",
        "leader only, gp_regression",
        "frame/context, gp_regression",
        "frame/context, gp_it2pfl",
        "frame/context, neural_network",
        "frame/context, gp_regression, tracker 2 mm / 20 ms",
    ]
    assert rows["reference"][0] is None
    leader_only = rows["leader only, gp_regression"][0]
    assert leader_only["input"] == ["action[leader_x,leader_y,leader_z]"]
    assert "context" not in leader_only
    assert rows["frame/context, gp_it2pfl"][0]["model"] == {"name": "gp_it2pfl", "n_rules": 32}
    assert rows["frame/context, gp_it2pfl"][2].endswith("block.gp_it2pfl.train.json")
    network = rows["frame/context, neural_network"]
    assert network[0]["model"] == {"name": "neural_network"}
    assert network[0]["input"] == BASE["input"] and network[2].endswith("with model neural_network")
    tracked = rows["frame/context, gp_regression, tracker 2 mm / 20 ms"]
    assert tracked[0] is rows["frame/context, gp_regression"][0]
    assert tracked[1] == frames_study.NOISY


def test_skipped_drivers_and_a_missing_aggregation_run_are_left_out(fitted, tmp_path):
    (tmp_path / "block.train.json").write_text(json.dumps(BASE))
    labels = [
        label
        for label, *_ in frames_study._drivers(
            "block",
            tmp_path,
            tmp_path / "work",
            tmp_path / "no_dagger_runs",
            baselines=False,
            skip=("reference", "leader only", "tracker"),
        )
    ]
    assert labels == ["frame/context, gp_regression"]


def test_the_table_names_the_config_of_each_row_and_the_versions_it_ran_with():
    from torch_it2pf.assist.experiment import package_versions

    versions = package_versions()
    assert versions["mujoco"][0].isdigit() and versions["gpytorch"][0].isdigit()
    row = {
        "successes": 3,
        "episodes": 4,
        "rmse": {"x": 0.001, "y": 0.02, "z": 0.003},
        "hold_fraction": 0.05,
        "config": "trainers/assist/block.train.json",
        "success_interval": [0.3006, 0.9544],
        "success_per_episode": [True, True, True, False],
    }
    baseline = {**row, "success_per_episode": [False, True, True, True]}
    text = frames_study._markdown(
        {
            "command": "cmd",
            "seeds": [2000, 2003],
            "versions": versions,
            "tasks": {"block": {"r": row, "frame/context, gp_it2pfl": {**row}, "nn": baseline}},
        }
    )
    assert "| r | 3/4 (0.30-0.95) | 1.00 | 1.0 / 20.0 / 3.0 | 5.0% | trainers/assist/block" in text
    # the config's own row is not tested against itself; one seed each way: p = 1
    assert "| frame/context, gp_it2pfl | 3/4 (0.30-0.95) | - |" in text
    assert "| nn | 3/4 (0.30-0.95) | 1.00 |" in text
    assert f"mujoco {versions['mujoco']}" in text and "Seeds 2000..2003" in text
