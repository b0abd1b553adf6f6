"""Console scripts it2pf-train / -eval / -tune: config files, dotted overrides, one-line errors."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from torch_it2pf.cli import evaluate as eval_cli
from torch_it2pf.cli import train as train_cli
from torch_it2pf.cli import tune as tune_cli
from torch_it2pf.training import TrainConfig
from torch_it2pf.training.command_line import parse_args

ROOT = Path(__file__).resolve().parents[1]
BALL = str(ROOT / "datasets" / "hand_foot_ball")
BASE = [
    "--dataset.root",
    BALL,
    "--input",
    "observation.leader_ee",
    "--output",
    "observation.follower_ee",
]


def _one_error_line(capsys, pattern: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: ") and re.search(pattern, err[0]), err[0]
    return err[0]


def _replace(argv: list[str], key: str, value: str) -> list[str]:
    out = list(argv)
    out[out.index(key) + 1] = value
    return out


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (
            _replace(BASE, "--input", "observation.leader"),
            r"unknown feature 'observation.leader'; available: observation.state \(14: .*"
            r"observation.leader_ee \(3: x, y, z\)",
        ),
        (
            _replace(BASE, "--input", "observation.state[20:30]"),
            r"observation.state\[20:30\]: slice bound 20 is out of range for 14 elements",
        ),
        (
            _replace(BASE, "--input", "observation.state[3:99]"),
            r"observation.state\[3:99\]: slice bound 99 is out of range for 14 elements",
        ),
        (
            _replace(BASE, "--input", "observation.state[7:7]"),
            r"observation.state\[7:7\] selects no elements; the feature has 14 \(indices 0..13\)",
        ),
        ([*BASE, "--threads", "0"], r"threads must be >= 1, got 0"),
        (
            _replace(BASE, "--output", "observation.follower_ee[3]"),
            r"index 3 is out of range for 3 elements \(valid -3..2\)",
        ),
        (
            _replace(BASE, "--output", "observation.follower_ee[x,w]"),
            r"no element named 'w'; its elements are x, y, z",
        ),
        (
            [*BASE, "--split.test_episodes", "[0,1,2,3,4]"],
            r"empty split: no training episode is left of the 5 episodes",
        ),
        (
            [*BASE, "--split.test", "0.6", "--split.val", "0.5"],
            r"empty split: split.test \+ split.val = 1.1 leaves nothing to train on",
        ),
        (
            _replace(BASE, "--dataset.root", "/nonexistent/dataset"),
            r"dataset path /nonexistent/dataset does not exist; pass --dataset.root",
        ),
        ([*BASE, "--dataset.rot", "x"], r"unknown option --dataset.rot; valid options: "),
        ([*BASE, "--model.name", "svm"], r"unknown model 'svm'; valid models: gp_it2pfl"),
        ([*BASE, "--model.n_rule", "3"], r"unknown option --model.n_rule for model 'gp_it2pfl'"),
        ([*BASE, "--model.n_rules", "four"], r"--model.n_rules must be int, got 'four'"),
        ([*BASE, "--config", "missing.yaml"], r"config file missing.yaml does not exist"),
        (BASE[2:], r"dataset.root is required: --dataset.root DIR"),
    ],
)
def test_train_errors_are_one_line_with_exit_status_2(argv, pattern, capsys):
    assert train_cli.main(argv) == 2
    _one_error_line(capsys, pattern)


def test_a_directory_that_is_not_a_lerobot_dataset(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("not a dataset")
    assert train_cli.main(_replace(BASE, "--dataset.root", str(tmp_path))) == 2
    _one_error_line(capsys, rf"{tmp_path} is not a LeRobot dataset: .*meta/info.json is missing")


def test_console_script_prints_no_traceback():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch_it2pf.cli.train",
            *_replace(BASE, "--dataset.root", "/nonexistent/dataset"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "error: dataset path /nonexistent/dataset does not exist; pass --dataset.root with the "
        "directory of a LeRobot dataset (it holds meta/info.json)"
    ]


def test_config_file_with_overrides_then_eval_and_tune(tmp_path, capsys):
    config = tmp_path / "experiment.yaml"
    config.write_text(f"""dataset: {{root: {BALL}, repo_id: torch-it2pf/hand_foot_ball}}
input: observation.leader_ee[x,y,z]
output: [observation.follower_ee]
split: {{train_episodes: [0, 1], test_episodes: [3]}}
model: {{name: gp_it2pfl, n_rules: 3, gp_observations: 32, gp_iterations: 5}}
output_dir: {tmp_path / "ignored"}
""")
    out = tmp_path / "run"
    assert (
        train_cli.main(
            [
                "--config",
                str(config),
                "--output_dir",
                str(out),
                "--model.chi",
                "1.8",
                "--plots",
                "false",
                "--progress",
                "false",
            ]
        )
        == 0
    )
    resolved = json.loads((out / "train_config.json").read_text())
    assert resolved["model"]["chi"] == 1.8 and resolved["model"]["gp_observations"] == 32
    assert not (tmp_path / "ignored").exists() and not (out / "plots").exists()
    assert (
        eval_cli.main(
            [
                "--checkpoints",
                str(out / "checkpoint"),
                "--labels",
                "IT2",
                "--output_dir",
                str(tmp_path / "eval"),
                "--plots",
                "false",
            ]
        )
        == 0
    )
    assert "| metric | IT2 |" in capsys.readouterr().out
    assert (
        tune_cli.main(
            [
                "--checkpoint",
                str(out / "checkpoint"),
                "--steps",
                "2",
                "--folds",
                "1",
                "--max_fit_samples",
                "200",
                "--output_dir",
                str(tmp_path / "tuned"),
                "--plots",
                "false",
                "--progress",
                "false",
            ]
        )
        == 0
    )
    notes = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note:")]
    tuned = json.loads((tmp_path / "tuned" / "checkpoint" / "config.json").read_text())
    if tuned["config"]["type_reducer"] == "soft":  # the tuned values were kept: it says so
        assert len(notes) == 1 and re.match(
            r"note: the tuned checkpoint uses type_reducer="
            r"'soft' \(temperature 0\.0\d+\) instead of "
            r"'exact'",
            notes[0],
        ), notes
    else:  # the untuned model was kept (validation did not improve): nothing switched
        assert tuned["config"]["type_reducer"] == "exact" and not notes, notes
    report = json.loads((tmp_path / "tuned" / "report.json").read_text())
    history = report["history"]
    assert len(history) == 3 and history[0] == report["initial_loss"]
    assert report["best_loss"] == min(history) < report["initial_loss"]  # the steps lowered it


def test_eval_and_tune_errors(tmp_path, capsys):
    assert eval_cli.main(["--checkpoints", str(tmp_path / "none")]) == 2
    _one_error_line(capsys, r"checkpoint directory .*none does not exist")
    assert eval_cli.main([]) == 2
    _one_error_line(capsys, r"give at least one checkpoint: --checkpoints DIR")
    gp = tmp_path / "gp"
    assert (
        train_cli.main(
            [
                *BASE,
                "--split.train_episodes",
                "[0]",
                "--split.test_episodes",
                "[1]",
                "--model.name",
                "gp_regression",
                "--model.max_train_points",
                "50",
                "--model.training_iterations",
                "3",
                "--output_dir",
                str(gp),
                "--plots",
                "false",
                "--progress",
                "false",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert tune_cli.main(["--checkpoint", str(gp / "checkpoint")]) == 2
    _one_error_line(
        capsys,
        r"it2pf-tune tunes GP-IT2PFL models; .* holds a 'gp_regression'|"
        r"holds a gp_regression model",
    )
    assert eval_cli.main(["--checkpoints", str(gp / "checkpoint"), "--part", "val"]) == 2
    _one_error_line(capsys, r"empty split: the val part has no episodes")
    block = str(ROOT / "datasets" / "hand_foot_block")
    assert eval_cli.main(["--checkpoints", str(gp / "checkpoint"), "--dataset.root", block]) == 2
    _one_error_line(
        capsys,
        r"recorded split belongs to .*hand_foot_ball; for .*hand_foot_block "
        r"give a split, e.g. --split.test 0.2",
    )


def test_switching_model_on_the_command_line_drops_the_files_model_fields():
    config = str(ROOT / "trainers" / "hand_foot_ball.json")
    nn = parse_args(
        TrainConfig,
        ["--config", config, "--model.name", "neural_network", "--model.max_epochs", "3"],
        "it2pf-train",
        "",
    )
    assert nn.model.name == "neural_network" and nn.model.params == {"max_epochs": 3}
    same = parse_args(
        TrainConfig, ["--config", config, "--model.name", "gp_it2pfl"], "it2pf-train", ""
    )
    assert same.model.params["n_rules"] == 4 and same.model.params["chi"] == 2.0
