"""Documented console-script options that had no test: each must visibly take effect."""

import json
from pathlib import Path

import pytest

from torch_it2pf.cli import assist as assist_cli
from torch_it2pf.cli import train as train_cli
from torch_it2pf.cli import tune as tune_cli
from torch_it2pf.registry import make_model
from torch_it2pf.sim import CONTROL_DT, make_env, make_operator, record_episode

ROOT = Path(__file__).resolve().parents[1]
BALL = ROOT / "datasets" / "hand_foot_ball"
PANDA = "torch_it2pf/sim/assets/panda.xml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A small GP-IT2PFL fitted by it2pf-train on two ball episodes."""
    out = tmp_path_factory.mktemp("options") / "run"
    assert (
        train_cli.main(
            [
                "--dataset.root",
                str(BALL),
                "--input",
                "observation.leader_ee",
                "--output",
                "observation.follower_ee",
                "--split.train_episodes",
                "[0,1]",
                "--split.test_episodes",
                "[3]",
                "--model.n_rules",
                "3",
                "--model.gp_observations",
                "32",
                "--model.gp_iterations",
                "5",
                "--output_dir",
                str(out),
                "--plots",
                "false",
                "--progress",
                "false",
            ]
        )
        == 0
    )
    return out


def test_tune_parameters_and_lr_are_honoured(run, tmp_path, capsys):
    out = tmp_path / "tuned"
    assert (
        tune_cli.main(
            [
                "--checkpoint",
                str(run / "checkpoint"),
                "--parameters",
                "alpha,chi",
                "--lr",
                "0.2",
                "--steps",
                "2",
                "--folds",
                "1",
                "--max_fit_samples",
                "200",
                "--output_dir",
                str(out),
                "--plots",
                "false",
                "--progress",
                "false",
            ]
        )
        == 0
    )
    report = json.loads((out / "report.json").read_text())
    before, after = report["hyperparameters_before"], report["hyperparameters_after"]
    changed = sorted(k for k in before if before[k] != after[k])
    header = json.loads((out / "checkpoint" / "config.json").read_text())
    assert header["extra"]["metadata"]["tuned"]["lr"] == 0.2
    assert report["kept_tuned"] and changed == ["alpha", "chi"], changed
    assert header["config"]["type_reducer"] == "soft"  # tuning differentiates through it
    assert (
        "note: the tuned checkpoint uses type_reducer='soft' (temperature 0.05) instead of "
        "'exact'" in capsys.readouterr().out
    )


def test_train_derived_features_from_the_command_line(tmp_path):
    out = tmp_path / "fk"
    assert (
        train_cli.main(
            [
                "--dataset.root",
                str(BALL),
                "--derived.left_ee.model",
                PANDA,
                "--derived.left_ee.joints",
                "observation.state[0:7]",
                "--derived.left_ee.end_link",
                "ee",
                "--input",
                "left_ee",
                "--output",
                "observation.follower_ee",
                "--split.train_episodes",
                "[0,1]",
                "--split.test_episodes",
                "[3]",
                "--model.name",
                "linear_tsk",
                "--model.n_rules",
                "2",
                "--output_dir",
                str(out),
                "--plots",
                "false",
                "--progress",
                "false",
            ]
        )
        == 0
    )
    metadata = json.loads((out / "checkpoint" / "config.json").read_text())["extra"]["metadata"]
    assert metadata["derived"]["left_ee"] == {
        "model": PANDA,
        "joints": "observation.state[0:7]",
        "end_link": "ee",
    }
    assert metadata["input_spec"] == ["left_ee[0:3]"]
    assert (
        json.loads((out / "train_config.json").read_text())["derived"]["left_ee"]["joints"]
        == "observation.state[0:7]"
    )


@pytest.fixture(scope="module")
def network(tmp_path_factory):
    """A small network fitted on the first 60 frames of ball episode 0 (seed 0 replays it)."""
    env = make_env("ball", 0)
    rec = record_episode(env, make_operator(env, 0), max_frames=60)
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
    return model.save(tmp_path_factory.mktemp("assist") / "nn")


def _assist(checkpoint, tmp_path, *extra):
    out = tmp_path / "out.json"
    assert (
        assist_cli.main(
            [
                "--task",
                "ball",
                "--checkpoint",
                str(checkpoint),
                "--episodes",
                "1",
                "--seed",
                "0",
                "--max-steps",
                "30",
                "--json",
                str(out),
                *extra,
            ]
        )
        == 0
    )
    return json.loads(out.read_text())["summary"]


def test_assist_safety_config_and_frames(network, tmp_path):
    default = _assist(network, tmp_path)
    config = tmp_path / "safety.json"
    config.write_text(json.dumps({"max_speed": 1e-3}))  # 1 mm/s: every move is limited
    frames = tmp_path / "frames"
    strict = _assist(network, tmp_path, "--safety-config", str(config), "--frames", str(frames))
    assert sum(strict["interventions"].values()) > sum(default["interventions"].values())
    strip = frames / "assist_ball_seed0.png"
    assert strip.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("content", ["[1, 2]", '{"max_sped": 1.0}', '{"max_speed": 1.0'])
def test_assist_bad_safety_config_is_one_error_line(network, tmp_path, capsys, content):
    config = tmp_path / "safety.json"
    config.write_text(content)
    with pytest.raises(SystemExit) as exit_:
        assist_cli.main(
            [
                "--task",
                "ball",
                "--checkpoint",
                str(network),
                "--episodes",
                "1",
                "--safety-config",
                str(config),
            ]
        )
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
