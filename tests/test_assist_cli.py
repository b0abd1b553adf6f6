"""``it2pf-assist``: eager and exported models, reference mode, JSON output, argument errors."""

import json
from pathlib import Path

import pytest

from torch_it2pf.cli.assist import main
from torch_it2pf.registry import make_model
from torch_it2pf.sim import CONTROL_DT, make_env, make_operator, record_episode

STEPS = 60  # recorded frames the model is fitted on
RUN = 30  # closed-loop steps per CLI run
BALL = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A small NN fitted on the first 60 frames of the shipped ball dataset's episode 0 (the
    recording is deterministic: seed 0 replays it), pointing to that dataset for calibration."""
    env = make_env("ball", 0)
    rec = record_episode(env, make_operator(env, 0), max_frames=STEPS)
    model = make_model("neural_network", progress=False, max_epochs=10)
    model.fit(rec.leader_target, rec.follower_target, CONTROL_DT)
    model.metadata = {
        "model_name": "neural_network",
        "input_features": ["action"],
        "input_names": ["leader_x", "leader_y", "leader_z"],
        "output_features": ["action"],
        "output_names": ["follower_x", "follower_y", "follower_z"],
        "dataset": {"root": str(BALL)},
        "train_episodes": [0],
    }
    return model.save(tmp_path_factory.mktemp("assist_cli") / "nn")


def _run(args, tmp_path, steps=RUN):
    out = tmp_path / "out.json"
    assert (
        main(
            [
                "--task",
                "ball",
                "--episodes",
                "1",
                "--seed",
                "0",
                "--max-steps",
                str(steps),
                "--json",
                str(out),
                *args,
            ]
        )
        == 0
    )
    return json.loads(out.read_text())


def test_safety_is_calibrated_on_the_training_data_of_the_metadata(checkpoint, tmp_path, capsys):
    result = _run(["--checkpoint", str(checkpoint)], tmp_path)
    assert result["driver"] == "neural_network, eager, safety on"
    assert (
        "it2pf-assist ball (neural_network, eager, safety on): success 0/1"
        in capsys.readouterr().out
    )
    # seed 0 replays the training episode: in distribution, never held
    assert result["summary"]["hold_fraction"] == 0.0
    assert result["summary"]["episodes"] == 1
    assert result["episodes"][0]["duration"] == pytest.approx(RUN * CONTROL_DT)


def test_exported_model_runs_without_safety(checkpoint, tmp_path):
    from torch_it2pf.export import export_checkpoint

    export_checkpoint(checkpoint, tmp_path / "nn.pt")
    result = _run(["--exported", str(tmp_path / "nn.pt"), "--no-safety"], tmp_path)
    assert result["driver"] == "neural_network, TorchScript, safety off"
    assert sum(result["summary"]["interventions"].values()) == 0
    assert result["summary"]["position_rmse"] > 0


def test_reference_mode_needs_no_model(tmp_path, capsys):
    result = _run(["--reference"], tmp_path)
    assert result["summary"]["position_rmse"] == 0.0
    assert "reference (scripted second limb)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, match",
    [
        (["--episodes", "0", "--reference"], "--episodes must be >= 1"),
        ([], "give --checkpoint or --exported"),
        (["--checkpoint", "/nonexistent/model"], "does not exist"),
    ],
)
def test_argument_errors_exit_2(args, match, capsys):
    with pytest.raises(SystemExit) as err:
        main(["--task", "ball", *args])
    assert err.value.code == 2
    assert match in capsys.readouterr().err


def test_safety_without_training_data_in_metadata_is_an_error(checkpoint, tmp_path, capsys):
    from torch_it2pf.registry import load_model

    model = load_model(checkpoint)
    del model.metadata["dataset"]
    path = model.save(tmp_path / "bare")
    with pytest.raises(SystemExit) as err:
        main(["--task", "ball", "--checkpoint", str(path), "--episodes", "1"])
    assert err.value.code == 2
    assert "calibrate the safety layer" in capsys.readouterr().err
