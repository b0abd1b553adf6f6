"""DAgger: assisted episodes labelled by the scripted expert are aggregated and refitted on."""

from pathlib import Path

import numpy as np

from torch_it2pf.assist import Assistant, SafetyConfig, StreamingPredictor, calibrate, run_episode
from torch_it2pf.assist.dagger import recorded_split, run_dagger
from torch_it2pf.assist.data import load_columns, training_inputs
from torch_it2pf.registry import load_model
from torch_it2pf.sim import make_env, make_operator

ROOT = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"
STEPS, SEED = 150, 5000


def test_one_iteration_aggregates_expert_labels_and_refits(tmp_path):
    config = {
        "dataset": {"root": str(ROOT)},
        "split": {"train_episodes": [0], "test_episodes": [4]},
        "input": ["action[leader_x,leader_y,leader_z]"],
        "output": ["action[follower_x,follower_y,follower_z]"],
        "context": {"start": {"source": "observation.object_pose[x,y]"}},
        "frames": {
            "o": {
                "origin": ["context.start[x,y]"],
                "input": ["action[leader_x,leader_y]"],
                "output": ["action[follower_x,follower_y]"],
            }
        },
        "model": {"name": "gp_it2pfl", "n_rules": 2, "gp_iterations": 10},
    }
    record = run_dagger(
        "ball", config, 1, 1, SEED, tmp_path, log=lambda line: None, max_steps=STEPS
    )
    assert [it["seeds"] for it in record["iterations"]] == [[SEED]]
    assert record["final_train_episodes"] == 2
    final = load_model(tmp_path / "final" / "checkpoint")
    assert final.metadata["train_episodes"] == [0, 5]  # the 5 recorded, then the new one
    # independently: the iteration-0 model in the loop, its visited states and expert labels
    model = load_model(tmp_path / "iter0" / "checkpoint")
    predictor = StreamingPredictor(model)
    env = make_env("ball", SEED)
    assistant = Assistant.build(
        predictor, env, SafetyConfig(), calibrate(predictor, training_inputs(model.metadata))
    )
    episode = run_episode(env, make_operator(env, SEED), assistant, max_steps=STEPS)
    root = tmp_path / "data_iter1"
    action = load_columns(root, "action", [5])[0]
    np.testing.assert_allclose(action[:, :3], episode.leader_target, atol=1e-6)
    np.testing.assert_allclose(action[:, 3:], episode.follower_reference, atol=1e-6)
    follower = load_columns(root, "observation.follower_ee", [5])[0]
    assert np.abs(follower[1:] - episode.follower_command[:-1]).max() < 0.05  # driven by it
    recorded = load_columns(ROOT, "action", [0, 4])
    np.testing.assert_array_equal(load_columns(root, "action", [0, 4])[1], recorded[1])


def test_the_config_split_is_kept_as_listed_an_empty_test_list_included():
    recorded = list(range(5))
    assert recorded_split({"train_episodes": recorded, "test_episodes": []}, recorded) == (
        recorded,
        [],
    )
    assert recorded_split({"train_episodes": [0, 1], "test_episodes": [4]}, recorded) == (
        [0, 1],
        [4],
    )
    assert recorded_split({}, recorded) == ([0, 1, 2, 3], [4])
    assert recorded_split({"test_episodes": [0]}, recorded) == ([1, 2, 3, 4], [0])
