"""The assistance experiment behind ``trainers/assist/results.{md,json}``.

For every task of the config: fit each model on the shipped dataset's training episodes (the
leader's signal -> the follower's commanded target), score it offline on the held-out episodes,
calibrate the safety layer on the training inputs, then run closed-loop episodes on fresh seeds
(``seeds``, none of them a recording seed) with the model driving the follower, and the same seeds
with the operator's own second limb (the reference). Where a model lists candidate overrides in
``select``, the candidate with the lowest held-out RMSE (each output's RMSE over its held-out
standard deviation, averaged) is kept; the held-out episodes are recorded data, never the
closed-loop seeds. Regenerate everything with::

    python -m torch_it2pf.assist.experiment --config trainers/assist/experiment.json

(``--tasks ball block`` runs a subset; each task's results go to ``<work_dir>/<task>.json`` and
the tables are rebuilt from all tasks present, :mod:`torch_it2pf.assist.report`). The
closed-loop seeds run as Ray tasks (:mod:`torch_it2pf.parallel`): a local Ray by default,
``--ray.address`` (or ``RAY_ADDRESS``) joins a cluster, ``--ray.off`` runs serially; every seed
is independent, so the numbers are the same either way.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torch_it2pf.assist.assistant import Assistant
from torch_it2pf.assist.data import load_columns
from torch_it2pf.assist.experiment_config import ExperimentConfig
from torch_it2pf.assist.fitting import (
    fit_task_model,
    held_out_rmse,
    load_task_episodes,
    selection_spec,
    task_columns,
)
from torch_it2pf.assist.frames import FrameRecorder
from torch_it2pf.assist.metrics import EpisodeMetrics, summarise
from torch_it2pf.assist.monitor import Calibration, calibrate
from torch_it2pf.assist.predictor import StreamingPredictor
from torch_it2pf.assist.report import write_report
from torch_it2pf.assist.runner import run_episode
from torch_it2pf.assist.safety import SafetyConfig
from torch_it2pf.parallel import RayConfig, parallel_map
from torch_it2pf.registry import load_model
from torch_it2pf.sim import PoseTracker, TrackerConfig, make_env, make_operator
from torch_it2pf.training.command_line import run_options_cli

__all__ = ["SeedJob", "closed_loop", "main", "package_versions", "run_seed", "run_task"]


def _train(cfg: ExperimentConfig, task: str, name: str, episodes: dict, reuse: bool) -> dict:
    data, cols = cfg.tasks[task], task_columns(cfg, task)
    path = Path(cfg.work_dir) / task / name
    candidates = cfg.select.get(name, [{}])
    record = {"checkpoint": str(path), "selection": []}
    if reuse and (path / "config.json").is_file():
        model = load_model(path)
        record["selected"] = json.loads((path.parent / f"{name}.selected.json").read_text())
    else:
        best = None
        spread = np.concatenate(episodes["y_test"]).std(0)
        for extra in candidates:
            overrides = {**cfg.models[name], **extra}
            start = time.perf_counter()
            model = fit_task_model(name, overrides, data, cols, episodes)
            rmse = held_out_rmse(model, episodes["x_test"], episodes["y_test"])
            record["selection"].append(
                {
                    "overrides": overrides,
                    "held_out_rmse": rmse,
                    "fit_s": time.perf_counter() - start,
                }
            )
            score = float(np.mean(np.asarray(rmse) / spread))
            record["selection"][-1]["score"] = score
            if best is None or score < best[1]:
                best = (model, score, overrides)
        model, _, overrides = best
        model.save(path)
        record["selected"] = overrides
        (path.parent / f"{name}.selected.json").write_text(json.dumps(overrides))
    record["held_out_rmse"] = dict(
        zip(
            cols["output"][1],
            held_out_rmse(model, episodes["x_test"], episodes["y_test"]),
            strict=True,
        )
    )
    record["model"] = model
    return record


#: The libraries a closed-loop figure depends on beyond this package (the fits' solvers, the
#: simulator), recorded with every result.
VERSIONED = ("torch", "gpytorch", "linear_operator", "mujoco", "numpy", "pytorch_kinematics")


def package_versions() -> dict[str, str]:
    """``{package: version}`` of :data:`VERSIONED` and this package, as installed."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("torch-it2pf", *VERSIONED):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


@dataclass(frozen=True)
class SeedJob:
    """One closed-loop episode, as a self-contained Ray task (:func:`run_seed`).

    Attributes:
        task: the simulated task.
        seed: its seed (the scene, the operator and the tracker's noise).
        model: the fitted model; None: the operator's own second limb (the reference).
        safety: safety thresholds; None turns the safety layer off.
        calibration: training-data scores of the hold tests; None leaves them off.
        tracking: tracker imperfections (None: exact poses at once).
        context_samples: tracker readings averaged into each context value.
        record: keep the rendered frames of the episode.
    """

    task: str
    seed: int
    model: torch.nn.Module | None = None
    safety: SafetyConfig | None = None
    calibration: Calibration | None = None
    tracking: TrackerConfig | None = None
    context_samples: int = 1
    record: bool = False


def run_seed(job: SeedJob) -> tuple[EpisodeMetrics, FrameRecorder | None]:
    """Run ``job``'s episode: ``(metrics, frames)`` (frames only if asked)."""
    env = make_env(job.task, job.seed)
    assistant = (
        None
        if job.model is None
        else Assistant.build(
            StreamingPredictor(job.model),
            env,
            job.safety,
            job.calibration,
            PoseTracker(job.tracking, job.seed),
            job.context_samples,
        )
    )
    recorder = FrameRecorder() if job.record else None
    episode = run_episode(env, make_operator(env, job.seed), assistant, on_step=recorder)
    env.close()
    return EpisodeMetrics.of(episode), recorder


def closed_loop(
    cfg: ExperimentConfig,
    task: str,
    model,
    safety: bool,
    frames: Path | None = None,
    ray: RayConfig | None = None,
) -> dict:
    """Run ``model`` (None: the reference) on every seed; summary and per-episode metrics.

    Each seed is one task of :func:`~torch_it2pf.parallel.parallel_map` (``ray``; default
    serial): a fresh environment, operator and predictor stream, so the metrics do not depend on
    where or in which order the seeds ran.
    """
    calibration = None
    if model is not None and safety:
        data = cfg.tasks[task]
        cols = task_columns(cfg, task)["input"]
        inputs = load_columns(
            data.dataset, selection_spec(*cols), data.train_episodes, data.repo_id
        )
        calibration = calibrate(StreamingPredictor(model), inputs)
    jobs = [
        SeedJob(
            task,
            seed,
            model,
            cfg.safety if safety and model is not None else None,
            calibration,
            record=frames is not None and i == 0,
        )
        for i, seed in enumerate(cfg.seeds)
    ]
    runs = parallel_map(run_seed, jobs, ray or RayConfig(off=True))
    per_episode = [metrics for metrics, _ in runs]
    recorder = runs[0][1]
    if recorder is not None:
        outcome = "success" if per_episode[0].success else "failure"
        recorder.save_strip(
            frames, title=f"{task}: GP-IT2PFL drives the follower (seed {cfg.seeds[0]}, {outcome})"
        )
    out = {
        "summary": summarise(per_episode),
        "episodes": [dataclasses.asdict(m) for m in per_episode],
    }
    if calibration is not None:
        out["calibration"] = dataclasses.asdict(calibration)
    return out


def run_task(
    cfg: ExperimentConfig, task: str, reuse: bool = False, ray: RayConfig | None = None
) -> dict:
    """Train (or reuse) every model of ``task``, run the closed loop (seeds as ``ray`` tasks,
    default serial), write its JSON."""
    data, cols = cfg.tasks[task], task_columns(cfg, task)
    load = load_task_episodes(cfg, task)
    result: dict[str, Any] = {
        "task": task,
        "dataset": data.dataset,
        "recording_seed": data.recording_seed,
        "train_episodes": list(data.train_episodes),
        "test_episodes": list(data.test_episodes),
        "seeds": list(cfg.seeds),
        "train_frames": int(sum(len(x) for x in load["x_train"])),
        "input": {"feature": cols["input"][0], "names": cols["input"][1]},
        "output": {"feature": cols["output"][0], "names": cols["output"][1]},
        "safety": dataclasses.asdict(cfg.safety),
        "versions": package_versions(),
        "runs": {},
    }
    result["runs"]["reference"] = closed_loop(cfg, task, None, safety=False, ray=ray)
    for name in cfg.models:
        trained = _train(cfg, task, name, load, reuse)
        model = trained.pop("model")
        frames = (
            Path(cfg.frames_dir) / f"assist_{task}.png"
            if cfg.frames_dir and name == "gp_it2pfl"
            else None
        )
        result["runs"][name] = {**trained, **closed_loop(cfg, task, model, True, frames, ray)}
        if name in cfg.without_safety:
            result["runs"][f"{name} (no safety)"] = closed_loop(cfg, task, model, False, ray=ray)
    path = Path(cfg.work_dir) / f"{task}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1))
    return result


@dataclass
class ExperimentOptions:
    """Options of ``python -m torch_it2pf.assist.experiment``.

    Attributes:
        config: the experiment file (e.g. trainers/assist/experiment.json).
        tasks: subset of the config's tasks (default all).
        reuse: reuse saved checkpoints.
        report_only: only rebuild the tables from the task JSONs present.
        ray: where the closed-loop seeds run (a local Ray by default; --ray.off serially).
    """

    config: str = ""
    tasks: list[str] | None = None
    reuse: bool = False
    report_only: bool = False
    ray: RayConfig = field(default_factory=RayConfig)

    def __post_init__(self) -> None:
        if not self.config:
            raise ValueError("give the experiment file: --config trainers/assist/experiment.json")


def main(argv: list[str] | None = None) -> int:
    """``python -m torch_it2pf.assist.experiment --config CONFIG [--tasks T ...] [--reuse]``."""
    prog, about = "python -m torch_it2pf.assist.experiment", __doc__.split("\n")[0]
    return run_options_cli(ExperimentOptions, argv, prog, about, _experiment, options_file=False)


def _experiment(options: ExperimentOptions, argv: list[str]) -> None:
    cfg = ExperimentConfig.from_json(options.config)
    tasks = cfg.check_tasks(options.tasks)
    if not options.report_only:
        for task in tasks:
            run_task(cfg, task, reuse=options.reuse, ray=options.ray)
            print(f"{task}: done", flush=True)
    paths = write_report(cfg)
    print("wrote " + ", ".join(str(p) for p in paths))


if __name__ == "__main__":
    raise SystemExit(main())
