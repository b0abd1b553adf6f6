"""Ray tasks give the serial run's numbers: parallel_map, cross-validation folds and candidates,
closed-loop assistance seeds."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from torch_it2pf.parallel import RayConfig, parallel_map
from torch_it2pf.training.command_line import ParallelRecipeOptions, parse_args

ROOT = Path(__file__).resolve().parents[1]
PEG = ROOT / "datasets" / "peg_transfer"


def _square_and_threads(value: int) -> tuple[int, int]:
    import torch

    return value * value, torch.get_num_threads()


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    # the workers cannot import this test module: ship its functions by value
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield RayConfig(num_cpus=2)
    ray.shutdown()


def test_ray_options_on_the_command_line():
    def parse(*argv):
        return parse_args(ParallelRecipeOptions, ["r.json", *argv], "study", "", ("recipe",)).ray

    assert parse("--ray.off", "--ray.num_cpus", "3") == RayConfig(off=True, num_cpus=3)
    ray = parse("--ray.address", "10.0.0.1:6379")
    assert ray.address == "10.0.0.1:6379" and not ray.off
    with pytest.raises(ValueError, match="threads must be >= 1"):
        RayConfig(threads=0)
    with pytest.raises(ValueError, match="num_cpus must be >= 1"):
        parse("--ray.num_cpus", "0")


def test_serial_map_keeps_order_and_runs_one_thread():
    assert parallel_map(_square_and_threads, [3, 1, 2], RayConfig(off=True)) == [
        (9, 1),
        (1, 1),
        (4, 1),
    ]


def test_ray_map_equals_serial(local_ray):
    items = list(range(6))
    assert parallel_map(_square_and_threads, items, local_ray) == parallel_map(
        _square_and_threads, items, RayConfig(off=True)
    )


def test_cross_validation_on_ray_equals_serial(local_ray, tmp_path):
    from torch_it2pf.training.cross_validation import run_cross_validation

    recipe = {
        "experiment": "tiny",
        "input": "observation.leader_ee[x,y,z]",
        "output": "observation.follower_ee[z]",
        "tasks": {"Peg": {"root": str(PEG)}},
        "models": {
            "TSK2": {"name": "linear_tsk", "n_rules": 2},
            "GP": {"name": "gp_it2pfl", "n_rules": 2, "gp_observations": 32, "gp_iterations": 5},
        },
    }
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    serial = run_cross_validation(
        path, tmp_path / "serial", log=lambda _: None, ray=RayConfig(off=True)
    )
    remote = run_cross_validation(path, tmp_path / "ray", log=lambda _: None, ray=local_ray)
    assert remote == serial
    assert len(serial["Peg"]["candidates"]["GP"]["folds"]) >= 2


def test_closed_loop_seeds_on_ray_equal_serial(local_ray):
    from torch_it2pf.assist.experiment import closed_loop
    from torch_it2pf.assist.experiment_config import ExperimentConfig, TaskData
    from torch_it2pf.assist.fitting import fit_task_model, load_task_episodes, task_columns

    cfg = ExperimentConfig(
        tasks={"ball": TaskData(str(ROOT / "datasets" / "hand_foot_ball"), 0, (0, 1), (2,))},
        seeds=(1000, 1001),
        models={"gp_it2pfl": {"n_rules": 2, "gp_observations": 32, "gp_iterations": 5}},
    )
    episodes = load_task_episodes(cfg, "ball")
    model = fit_task_model(
        "gp_it2pfl", cfg.models["gp_it2pfl"], cfg.tasks["ball"], task_columns(cfg, "ball"), episodes
    )
    serial = closed_loop(cfg, "ball", model, safety=True, ray=RayConfig(off=True))
    remote = closed_loop(cfg, "ball", model, safety=True, ray=local_ray)
    # a failed episode's completion time is NaN: compare the JSON the experiment writes
    assert json.dumps(remote, sort_keys=True) == json.dumps(serial, sort_keys=True)
    assert len(serial["episodes"]) == 2


def test_frames_study_seeds_on_ray_equal_serial_with_a_noisy_lossy_tracker(local_ray, tmp_path):
    from _context import ball_frame_config

    from torch_it2pf.assist.frames_study import closed_loop
    from torch_it2pf.sim import TrackerConfig
    from torch_it2pf.training.config import TrainConfig
    from torch_it2pf.training.overrides import build_config
    from torch_it2pf.training.trainer import train

    small = {"name": "gp_it2pfl", "n_rules": 2, "gp_observations": 32, "gp_iterations": 5}
    config = ball_frame_config(tmp_path / "run", small)
    model = train(build_config(TrainConfig, config), log=lambda line: None).model
    tracking = TrackerConfig(noise=0.002, latency=0.02, dropout=0.05)
    seeds = [3001, 3002]
    serial = closed_loop("ball", model, seeds, tracking, ray=RayConfig(off=True))
    remote = closed_loop("ball", model, seeds, tracking, ray=local_ray)
    assert json.dumps(remote, sort_keys=True) == json.dumps(serial, sort_keys=True)
    assert serial["episodes"] == 2 and serial["hold_fraction"] > 0  # the dropouts were held


def test_cross_operator_splits_on_ray_equal_serial(local_ray, tmp_path):
    from torch_it2pf.training.cross_operator import run_cross_operator

    part = {"episodes": 1, "samples": 200}
    recipe = {
        "experiment": "tiny",
        "output_dir": str(tmp_path / "out"),
        "splits": {
            f"nominal -> brisk {seed}": {
                "kind": "synthetic",
                "train": {"profile": "nominal", "seed": seed, **part},
                "test": {"profile": "brisk", "seed": seed + 10, **part},
            }
            for seed in (1, 2)
        },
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
    one = RayConfig(off=True, threads=1)
    serial = run_cross_operator(path, tmp_path / "serial", log=lambda _: None, ray=one)
    remote = run_cross_operator(path, tmp_path / "ray", log=lambda _: None, ray=local_ray)
    assert remote["summary"] == serial["summary"]
    for name, split in serial["splits"].items():
        assert remote["splits"][name]["rmse"] == split["rmse"]


def test_recording_episodes_on_ray_equal_serial_and_their_own_seeds(local_ray, tmp_path):
    """``it2pf-record --episode-seeds``: the Ray run writes the serial run's frames, and
    episode i is the episode a fresh environment and operator seeded seed + i record."""
    from _parquet import parquet_columns

    from torch_it2pf.cli.record import main as record
    from torch_it2pf.data.recording import episode_frames
    from torch_it2pf.sim.episode import record_seeded_episode

    args = ["--task", "ball", "--episodes", "2", "--seed", "50", "--max-frames", "40"]
    ray_args = ["--ray.num_cpus", str(local_ray.num_cpus)]
    assert record([*args, "--episode-seeds", "--ray.off", "--root", str(tmp_path / "a")]) == 0
    assert record([*args, "--episode-seeds", *ray_args, "--root", str(tmp_path / "b")]) == 0
    keys = ["action", "observation.state", "observation.object_pose"]
    serial, remote = (parquet_columns(tmp_path / d, keys) for d in ("a", "b"))
    for key in keys:
        np.testing.assert_array_equal(remote[key], serial[key])
    second = record_seeded_episode("ball", 51, "nominal", 40)
    frames = np.stack([f["action"] for f in episode_frames(second)]).astype(np.float64)
    np.testing.assert_array_equal(serial["action"][40:], frames)


def test_tuning_restarts_on_ray_equal_serial(local_ray):
    """``it2pf-tune --restarts``: restart 0 is the plain run; Ray gives the serial records to
    rounding (the unrolled RLS is a TorchScript function, whose profiling executor switches to
    its optimised graph after a few calls: a fresh worker and this process differ by ~1e-16)."""
    import copy
    from functools import partial

    import torch
    from test_tuning import _small

    from torch_it2pf.training.tuner import _restart, optimize

    model, _, data = _small()
    options = {"names": None, "steps": 3, "lr": 0.05, "progress": False, "fold_mean": "geometric"}
    restart = partial(_restart, model, [data], first=7, **options)
    serial = parallel_map(restart, [7, 8], RayConfig(off=True))
    remote = parallel_map(restart, [7, 8], local_ray)
    for (record, values), (ray_record, ray_values) in zip(serial, remote, strict=True):
        assert ray_record["history"] == pytest.approx(record["history"], rel=1e-12, abs=0)
        for name, value in values.items():
            torch.testing.assert_close(ray_values[name], value, rtol=1e-10, atol=1e-12)
    plain = copy.deepcopy(model)
    record = optimize(plain, [data], None, 3, 0.05, False, "geometric")
    assert serial[0][0]["history"] == pytest.approx(record["history"], rel=1e-12, abs=0)
    assert serial[1][0]["history"][0] != record["history"][0]  # restart 1 starts elsewhere
