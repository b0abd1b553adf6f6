"""Training and evaluation end to end: a shipped dataset and a bimanual joint-space dataset.

Metrics written by the trainer are checked against an independent computation: the dataset's
parquet file read with pyarrow, the checkpoint reloaded, the RMSE in NumPy.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from _parquet import parquet_columns

from torch_it2pf.models import GPIT2PFLConfig
from torch_it2pf.registry import load_model
from torch_it2pf.training import (
    DatasetConfig,
    EvalConfig,
    ForwardKinematicsConfig,
    ModelConfig,
    SplitConfig,
    TrainConfig,
    evaluate,
    train,
)
from torch_it2pf.training.command_line import parse_args
from torch_it2pf.training.experiments import run_recipe
from torch_it2pf.training.handover import handover_timing

ROOT = Path(__file__).resolve().parents[1]
BALL = ROOT / "datasets" / "hand_foot_ball"
PANDA = str(ROOT / "torch_it2pf" / "sim" / "assets" / "panda.xml")
SMALL = {"gp_observations": 48, "gp_iterations": 10, "n_rules": 3}


def _quiet(_message: str) -> None:
    pass


@pytest.fixture(scope="module")
def ball_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ball")
    config = TrainConfig(
        dataset=DatasetConfig(str(BALL)),
        input=["observation.leader_ee"],
        output=["observation.follower_ee[x,y,z]"],
        split=SplitConfig(train_episodes=[0, 1], test_episodes=[4]),
        model=ModelConfig("gp_it2pfl", SMALL),
        output_dir=str(out / "gp"),
        progress=False,
    )
    return config, train(config, log=_quiet)


def test_train_writes_checkpoint_config_metrics_and_plots(ball_run):
    config, result = ball_run
    out = Path(config.output_dir)
    for name in (
        "checkpoint/model.safetensors",
        "checkpoint/config.json",
        "train_config.json",
        "metrics.json",
        "plots/predictions_episode4.png",
        "plots/membership_gp_it2pfl_episode4.png",
    ):
        assert (out / name).is_file(), name
    assert (out / "plots/predictions_episode4.png").read_bytes()[:4] == b"\x89PNG"
    resolved = json.loads((out / "train_config.json").read_text())
    # the resolved config records the overrides and every default it ran with
    assert resolved["model"]["n_rules"] == 3 and resolved["model"]["chi"] == GPIT2PFLConfig().chi
    rerun = parse_args(TrainConfig, ["--config", str(out / "train_config.json")], "t", "")
    assert rerun.model.params["gp_observations"] == 48 and rerun.split == config.split


def test_metrics_match_an_independent_computation(ball_run):
    config, result = ball_run
    cols = parquet_columns(
        BALL, ["observation.leader_ee", "observation.follower_ee", "episode_index"]
    )
    episode = cols["episode_index"][:, 0]
    model = load_model(Path(config.output_dir) / "checkpoint")
    metrics = json.loads((Path(config.output_dir) / "metrics.json").read_text())
    for part, episodes in (("train", [0, 1]), ("test", [4])):
        rows = np.isin(episode, episodes)
        x, y = cols["observation.leader_ee"][rows], cols["observation.follower_ee"][rows]
        y_hat = model.predict(x, 0.01, episode[rows].astype(int)).numpy()
        rmse = np.sqrt(((y - y_hat) ** 2).mean(axis=0))
        for k, axis in enumerate("xyz"):
            assert metrics[part][f"rmse_{axis}"] == pytest.approx(rmse[k], rel=1e-6)
        assert metrics[part]["mean_axis_rmse"] == pytest.approx(rmse.mean(), rel=1e-6)
        assert 0.0 < metrics[part]["mean_fou_width"] < 1.0
    test_y = cols["observation.follower_ee"][episode == 4]
    assert metrics["test"]["mean_axis_rmse"] < 0.5 * test_y.std(axis=0).mean()
    meta = model.metadata
    train_y = cols["observation.follower_ee"][np.isin(episode, [0, 1])]
    assert meta["input_names"] == ["x", "y", "z"] and meta["fps"] == 100
    assert (meta["train_episodes"], meta["test_episodes"]) == ([0, 1], [4])
    assert meta["input_features"] == ["observation.leader_ee"]
    np.testing.assert_allclose(meta["workspace_bounds"]["lower"], train_y.min(0), rtol=1e-7)
    np.testing.assert_allclose(meta["workspace_bounds"]["upper"], train_y.max(0), rtol=1e-7)


def test_evaluate_compares_checkpoints_table_i_style(ball_run, tmp_path):
    config, result = ball_run
    linear = train(
        TrainConfig(
            dataset=config.dataset,
            input=config.input,
            output=config.output,
            split=config.split,
            model=ModelConfig("linear_tsk", {"n_rules": 3}),
            output_dir=str(tmp_path / "lin"),
            plots=False,
            progress=False,
        ),
        log=_quiet,
    )
    checkpoints = [str(result.checkpoint), str(linear.checkpoint)]
    ev = evaluate(
        EvalConfig(checkpoints=checkpoints, output_dir=str(tmp_path / "eval")), log=_quiet
    )
    assert list(ev.results) == ["gp_it2pfl", "linear_tsk"]
    for label, run in (("gp_it2pfl", result), ("linear_tsk", linear)):
        for key, value in run.metrics["test"].items():
            assert ev.results[label][key] == pytest.approx(value, rel=1e-9), key
    lines = (tmp_path / "eval" / "results.md").read_text().splitlines()
    assert "| metric | gp_it2pfl | linear_tsk |" in lines
    row = next(line for line in lines if line.startswith("| mean axis RMSE"))
    assert f"{result.metrics['test']['mean_axis_rmse']:.4g}" in row
    saved = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert saved["results"]["linear_tsk"]["rmse_y"] == pytest.approx(
        linear.metrics["test"]["rmse_y"]
    )
    plots = sorted(p.name for p in (tmp_path / "eval" / "plots").iterdir())
    assert plots == ["membership_gp_it2pfl_episode4.png", "predictions_episode4.png"]


@pytest.fixture(scope="module")
def bimanual(tmp_path_factory):
    """One 40 s episode at 50 fps of two 7-joint arms in one ``observation.state``: the right
    arm's joints follow a lagged, mixed copy of the left arm's periodic motion."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("aloha") / "bimanual"
    fps, seconds = 50, 40
    t = np.arange(fps * seconds) / fps
    rng = np.random.default_rng(0)
    centre = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.5])
    amplitude, phase = rng.uniform(0.2, 0.5, 7), rng.uniform(0, 2 * np.pi, 7)
    angle = 2 * np.pi * t[:, None] / 6.0 + phase
    left = centre + amplitude * (np.sin(angle) + 0.3 * np.sin(2 * angle))
    lagged = centre + amplitude * (np.sin(angle - 0.4) + 0.3 * np.sin(2 * angle - 0.8))
    mix = np.eye(7) + 0.2 * rng.standard_normal((7, 7))
    right = centre + (lagged - centre) @ mix.T * 0.8
    state = np.hstack([left, right]) + 1e-4 * rng.standard_normal((len(t), 14))
    names = [f"left_joint{i}" for i in range(7)] + [f"right_joint{i}" for i in range(7)]
    ds = LeRobotDataset.create(
        repo_id="test/bimanual",
        fps=fps,
        features={
            "observation.state": {"dtype": "float32", "shape": (14,), "names": names},
            "action": {"dtype": "float32", "shape": (14,), "names": names},
        },
        root=root,
        robot_type="bimanual",
        use_videos=False,
        video_backend="pyav",
    )
    for row in state.astype(np.float32):
        ds.add_frame({"observation.state": row, "action": row, "task": "wave"})
    ds.save_episode()
    ds.finalize()
    return root, state


def test_single_episode_joint_space_dataset_by_slices(bimanual, tmp_path):
    root, state = bimanual
    messages = []
    result = train(
        TrainConfig(
            dataset=DatasetConfig(str(root), "test/bimanual"),
            input=["observation.state[0:3]"],
            output=["observation.state[right_joint0,right_joint1,9]"],
            model=ModelConfig("gp_it2pfl", SMALL),
            output_dir=str(tmp_path / "joints"),
            progress=False,
        ),
        log=messages.append,
    )
    assert any("one episode: split in time with a gap of 3 s" in m for m in messages)
    split = result.data.split
    assert split.in_time and split.test[0].start == split.train[0].stop + 150
    assert result.data.output_names == ["right_joint0", "right_joint1", "right_joint2"]
    test_y = state[split.test[0].start : split.test[0].stop, 7:10]
    assert result.metrics["test"]["mean_axis_rmse"] < 0.1 * test_y.std(axis=0).mean()
    ev = evaluate(
        EvalConfig(
            checkpoints=[str(result.checkpoint)], output_dir=str(tmp_path / "eval"), plots=False
        ),
        log=_quiet,
    )
    assert ev.results["gp_it2pfl"]["rmse_eq24"] == pytest.approx(
        result.metrics["test"]["rmse_eq24"], rel=1e-9
    )


def test_task_space_learning_through_derived_forward_kinematics(bimanual, tmp_path):
    root, state = bimanual
    derived = {
        "left_ee": ForwardKinematicsConfig(PANDA, "observation.state[0:7]", "ee"),
        "right_ee": ForwardKinematicsConfig(PANDA, "observation.state[7:14]", "ee"),
    }
    result = train(
        TrainConfig(
            dataset=DatasetConfig(str(root)),
            input=["left_ee"],
            output=["right_ee[x,y,z]"],
            derived=derived,
            model=ModelConfig("gp_it2pfl", SMALL),
            output_dir=str(tmp_path / "fk"),
            plots=False,
            progress=False,
        ),
        log=_quiet,
    )
    assert result.model.metadata["derived"]["right_ee"]["joints"] == "observation.state[7:14]"
    split = result.data.split
    test = slice(split.test[0].start, split.test[0].stop)
    from torch_it2pf.data.derived import ForwardKinematicsFeature

    fk = ForwardKinematicsFeature(
        "r",
        PANDA,
        "observation.state[7:14]",
        "ee",
        {"observation.state": {"shape": (14,), "names": None}},
    )
    test_y = fk.compute({"observation.state": state[test]})
    np.testing.assert_allclose(result.data.part("test").y, test_y, rtol=0, atol=1e-5)
    assert result.metrics["test"]["mean_axis_rmse"] < 0.1 * test_y.std(axis=0).mean()
    # it2pf-eval rebuilds the FK features from the checkpoint's metadata alone
    ev = evaluate(
        EvalConfig(
            checkpoints=[str(result.checkpoint)], output_dir=str(tmp_path / "eval"), plots=False
        ),
        log=_quiet,
    )
    assert ev.results["gp_it2pfl"]["mean_axis_rmse"] == pytest.approx(
        result.metrics["test"]["mean_axis_rmse"], rel=1e-9
    )


def test_handover_timing_closed_form():
    t = np.arange(500) * 0.01
    true = np.where(t < 2.0, 0.3, 0.9)  # opens at 2.00 s
    pred = 0.3 + 0.6 * np.clip((t - 1.5) / 1.0, 0, 1)  # ramp, crosses 0.6 just after 2.00 s
    pred[:5] = 0.8  # a start-up transient above the threshold is not an opening
    timing = handover_timing(true, pred, threshold=0.6, dt=0.01)
    assert timing["true_s"] == pytest.approx(2.00) and timing["predicted_s"] == pytest.approx(2.01)
    assert timing["difference_s"] == pytest.approx(0.01)
    assert handover_timing(true, np.zeros(500), 0.6, 0.01)["difference_s"] is None
    chatter = pred.copy()
    chatter[100:110] = 0.7  # 0.1 s above the threshold at 1.00 s: shorter than the hold
    assert handover_timing(true, chatter, 0.6, 0.01)["predicted_s"] == pytest.approx(2.01)
    assert handover_timing(true, chatter, 0.6, 0.01, hold_s=0.1)["predicted_s"] == pytest.approx(
        1.00
    )
    assert handover_timing(true, chatter, 0.6, 0.01, hold_s=0.0)["predicted_s"] == pytest.approx(
        1.00
    )
    late = np.where(t < 4.9, 0.3, 0.9)  # opens 0.1 s before the end: holds to the end
    assert handover_timing(true, late, 0.6, 0.01)["predicted_s"] == pytest.approx(4.90)
    with pytest.raises(ValueError, match="hold_s must be >= 0"):
        handover_timing(true, pred, 0.6, 0.01, hold_s=-1.0)
    with pytest.raises(ValueError, match="differ in shape"):
        handover_timing(true, pred[:-1], 0.6, 0.01)


def test_experiment_recipe_writes_tables_and_figures(tmp_path):
    peg = ROOT / "datasets" / "peg_transfer"
    recipe = {
        "experiment": "tiny",
        "output_dir": str(tmp_path / "results"),
        "runs_dir": str(tmp_path / "runs"),
        "input": "observation.leader_ee[x,y,z,theta]",
        "output": "observation.follower_ee[x,y,z,theta]",
        "split": {"train_episodes": [0, 1], "test_episodes": [3]},
        "tasks": {"Peg": {"root": str(peg)}, "Missing": {"root": str(tmp_path / "none")}},
        "models": {"TSK": {"name": "linear_tsk", "n_rules": 2}},
        "tuned": {"TSK tuned": {"from": "TSK", "folds": 1, "steps": 1, "max_fit_samples": 100}},
        "handover": {"axis": "theta"},
    }
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    messages = []
    tasks = run_recipe(path, log=messages.append)
    assert list(tasks) == ["Peg"] and any("[Missing] skipped" in m for m in messages)
    results = json.loads((tmp_path / "results" / "results.json").read_text())["tasks"]["Peg"]
    assert list(results["results"]) == ["TSK", "TSK tuned"]
    assert results["results"]["TSK"]["rmse_theta_deg"] == pytest.approx(
        np.degrees(results["results"]["TSK"]["rmse_theta"])
    )
    cols = parquet_columns(peg, ["observation.follower_ee", "episode_index"])
    train_theta = cols["observation.follower_ee"][np.isin(cols["episode_index"][:, 0], [0, 1]), 4]
    threshold = 0.5 * (train_theta.min() + train_theta.max())
    assert results["handover"]["threshold_rad"] == pytest.approx(threshold, rel=1e-6)
    for episode in ("3",):
        theta = cols["observation.follower_ee"][cols["episode_index"][:, 0] == int(episode), 4]
        above = theta > threshold
        rises = np.flatnonzero(above[1:] & ~above[:-1]) + 1
        expected = next(r for r in rises if above[r : r + 25].all()) * 0.01  # holds 0.25 s
        assert results["handover"]["episodes"][episode]["TSK"]["true_s"] == pytest.approx(expected)
    markdown = (tmp_path / "results" / "results.md").read_text()
    assert "| Peg |" in markdown and "Jaw opening time (first rise through" in markdown
    assert all((tmp_path / "results" / f).is_file() for f in results["figures"])
