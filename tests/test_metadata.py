"""One typed, versioned metadata record (torch_it2pf/metadata.py)."""

import pytest

from torch_it2pf.metadata import (
    METADATA_VERSION,
    Bounds,
    ModelMetadata,
    read_metadata,
    write_metadata,
)

TRAINER = {
    "model_name": "gp_it2pfl",
    "input_features": ["observation.leader_ee"],
    "output_features": ["observation.follower_ee"],
    "input_spec": ["observation.leader_ee[x,y,z]"],
    "output_spec": ["observation.follower_ee[x,y,z]"],
    "input_names": ["x", "y", "z"],
    "output_names": ["x", "y", "z"],
    "fps": 100.0,
    "dt": 0.01,
    "dataset": {"root": "/data/ball", "repo_id": "local/ball"},
    "split": {"train": [[0, 0, 100]]},
    "train_episodes": [0, 1],
    "test_episodes": [2],
    "workspace_bounds": {"lower": [0.0, -1.0, 0.0], "upper": [1.0, 1.0, 0.5]},
    "input_bounds": {"lower": [0.0, 0.0, 0.0], "upper": [1.0, 1.0, 1.0]},
}


def test_a_trainer_record_round_trips():
    record = read_metadata(TRAINER)
    assert record.workspace_bounds == Bounds((0.0, -1.0, 0.0), (1.0, 1.0, 0.5))
    assert record.version == METADATA_VERSION and record.test_episodes == (2,)
    assert write_metadata(record) == {**TRAINER, "version": METADATA_VERSION}
    assert read_metadata(write_metadata(record)) == record


def test_the_assistance_experiments_old_workspace_key_is_read():
    old = {"workspace": {"low": [0.0, 0.0], "high": [1.0, 2.0]}, "fps": 100}
    assert read_metadata(old).workspace_bounds == Bounds((0.0, 0.0), (1.0, 2.0))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"version": METADATA_VERSION + 1}, "upgrade torch-it2pf"),
        ({"version": True}, "version must be an int"),
        ({"colour": "red"}, "unknown metadata keys \\['colour'\\]"),
        ({"fps": "100"}, "positive number"),
        ({"test_episodes": [1.5]}, "list of ints"),
        ({"input_names": [1, 2]}, "list of strings"),
        ({"workspace_bounds": {"lower": [1.0], "upper": [0.0]}}, "lower <= upper"),
        ({"dataset": "ball"}, "must be a dict"),
    ],
)
def test_malformed_records_name_the_problem(data, message):
    with pytest.raises(ValueError, match=message):
        read_metadata(data)


def test_an_empty_record_is_the_default():
    assert read_metadata({}) == ModelMetadata()


def test_a_checkpoint_with_malformed_metadata_is_refused(tmp_path):
    import json

    from torch_it2pf import make_model
    from torch_it2pf._checkpoint import CheckpointError
    from torch_it2pf.registry import load_model
    from torch_it2pf.synthetic import make_coupled_limb_benchmark

    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=200, seed=6)
    model = make_model("linear_tsk").fit(data.x, data.y, data.dt, data.episode_index)
    model.metadata = dict(TRAINER)
    path = model.save(tmp_path / "ckpt")
    assert load_model(path).metadata == TRAINER
    config = path / "config.json"
    header = json.loads(config.read_text())
    header["extra"]["metadata"]["workspace_bounds"] = {"lower": [1.0], "upper": [0.0]}
    config.write_text(json.dumps(header))
    with pytest.raises(CheckpointError, match="malformed metadata"):
        load_model(path)


def test_beta0_of_one_round_trips(tmp_path):
    """beta0 = 1 is a raw +inf (logit of 1), a value a checkpoint may hold."""
    from torch_it2pf import GPIT2PFL, GPIT2PFLConfig
    from torch_it2pf.synthetic import make_coupled_limb_benchmark

    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=200, seed=6)
    model = GPIT2PFL(GPIT2PFLConfig(beta0=1.0, gp_observations=16, gp_iterations=2))
    model.fit(data.x, data.y, data.dt, data.episode_index)
    loaded = GPIT2PFL.load(model.save(tmp_path / "ckpt"))
    assert float(loaded.rls.beta0) == 1.0
