"""Closed-loop data aggregation (DAgger): the assistant drives, the scripted expert labels.

A model fitted on recorded two-limb demonstrations only ever saw states the expert's own second
limb produced; in the loop its errors take the scene elsewhere (the block slips, the leader's
script moves on) and it has no data there. One iteration here:

1. fit the train config's model on the aggregate dataset (the recorded episodes first, then
   every episode aggregated so far), as ``it2pf-train`` does;
2. run it in the loop, safety layer on, on ``episodes`` fresh seeds (never the evaluation
   seeds: pick them apart, e.g. 5000+), scoring success;
3. label every visited state with the scripted expert's follower command at that step (what
   the operator's second limb would have commanded) and append those episodes to the dataset.

The aggregate is a LeRobot dataset with the recording's features (``action`` = the leader's
command and the expert's follower label), written anew for every iteration
(``output_dir/data_iterK``), so each checkpoint is an ordinary ``it2pf-train`` run on it. One
command::

    python -m torch_it2pf.assist.dagger --task block --config trainers/assist/block.train.json \\
        --iterations 3 --episodes 8 --seed 5000 --output_dir outputs/dagger/block
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torch_it2pf._validation import check_choice
from torch_it2pf.assist.assistant import Assistant
from torch_it2pf.assist.data import training_inputs
from torch_it2pf.assist.metrics import EpisodeMetrics, summarise
from torch_it2pf.assist.monitor import calibrate
from torch_it2pf.assist.predictor import StreamingPredictor
from torch_it2pf.assist.runner import AssistEpisode, run_episode
from torch_it2pf.assist.safety import SafetyConfig
from torch_it2pf.data.recording import (
    TASK_TEXT,
    create_dataset,
    dataset_features,
    make_frame,
    quiet_recording_notices,
)
from torch_it2pf.data.source import LeRobotSource
from torch_it2pf.sim import TASKS, make_env, make_operator

__all__ = ["copy_episodes", "labelled_frames", "main", "recorded_split", "run_dagger"]


def copy_episodes(source: LeRobotSource, dataset, task: str) -> int:
    """Append every episode of ``source`` to the open LeRobot ``dataset``; returns the count."""
    keys = [k for k in dataset.meta.features if k in source.features]
    columns = source.read(keys)
    for seg in source.episodes:
        for row in range(seg.start, seg.stop):
            frame = {k: columns[k][row].astype(np.float32) for k in keys if k != "next.success"}
            frame["next.success"] = columns["next.success"][row].astype(bool)
            frame["task"] = TASK_TEXT[task]
            dataset.add_frame(frame)
        dataset.save_episode()
    return len(source.episodes)


def labelled_frames(episode: AssistEpisode, task: str):
    """The ``add_frame`` dicts of an assisted episode: the states it visited, the leader's
    command, and the expert's follower command as the follower's action."""
    if len(episode.observations) != len(episode):
        raise ValueError("run the episode with keep_observations=True")
    for t, obs in enumerate(episode.observations):
        yield make_frame(
            obs,
            episode.leader_target[t],
            episode.follower_reference[t],
            bool(episode.success[t]),
            TASK_TEXT[task],
        )


def _train(config_data: dict, root: Path, train_eps: list[int], test_eps: list[int], out: Path):
    from torch_it2pf.training.config import TrainConfig
    from torch_it2pf.training.overrides import build_config, merge_configs
    from torch_it2pf.training.trainer import train

    data = merge_configs(
        config_data,
        {
            "dataset": {"root": str(root)},
            "output_dir": str(out),
            "overwrite": True,
            "plots": False,
            "progress": False,
            "split": {"train_episodes": train_eps, "test_episodes": test_eps, "val_episodes": None},
        },
    )
    return train(build_config(TrainConfig, data), log=lambda line: None)


def recorded_split(split: dict, recorded: list[int]) -> tuple[list[int], list[int]]:
    """``(train, test)`` recorded episodes of a train config's ``split`` block: as listed, an
    explicit empty ``test_episodes`` included; without a test list the last recorded episode is
    held out, and without a train list every other episode trains."""
    listed_test = split.get("test_episodes")
    test = list(recorded[-1:] if listed_test is None else listed_test)
    train = list(split.get("train_episodes") or [e for e in recorded if e not in test])
    return train, test


def run_dagger(
    task: str,
    config_data: dict,
    iterations: int,
    episodes: int,
    seed: int,
    output_dir: Path,
    safety: SafetyConfig | None = None,
    log=print,
    max_steps: int | None = None,
) -> dict:
    """DAgger as in the module docstring; returns the per-iteration record (also written to
    ``output_dir/dagger.json``). The last checkpoint is ``output_dir/final/checkpoint``;
    ``max_steps`` caps the assisted episodes (quick checks).

    Raises:
        ValueError: on a bad task, count, or a dataset without the recording's features.
    """
    if task not in TASKS or iterations < 1 or episodes < 1:
        raise ValueError(
            f"need a task of {list(TASKS)}, iterations >= 1 and episodes >= 1; got "
            f"{task!r}, {iterations}, {episodes}"
        )
    safety = SafetyConfig() if safety is None else safety
    original = LeRobotSource(config_data["dataset"]["root"], config_data["dataset"].get("repo_id"))
    env = make_env(task, seed)
    missing = sorted(set(dataset_features(env)) - set(original.features))
    if missing:
        raise ValueError(
            f"{original.root} lacks {missing}; re-record it with it2pf-record "
            "(its card gives the command)"
        )
    train_eps, test_eps = recorded_split(
        config_data.get("split", {}), [s.episode for s in original.episodes]
    )
    if output_dir.exists():
        shutil.rmtree(output_dir)
    record = {
        "task": task,
        "seed_first": seed,
        "episodes_per_iteration": episodes,
        "recorded_train_episodes": list(train_eps),
        "test_episodes": test_eps,
        "iterations": [],
    }
    aggregated: list[list[dict]] = []
    for it in range(iterations + 1):
        root = output_dir / f"data_iter{it}"
        dataset = create_dataset(env, f"local/dagger_{task}", root)
        first = copy_episodes(original, dataset, task)
        for frames in aggregated:
            for frame in frames:
                dataset.add_frame(dict(frame))  # add_frame takes 'task' out of its argument
            dataset.save_episode()
        dataset.finalize()
        eps = train_eps + list(range(first, first + len(aggregated)))
        run = _train(config_data, root, eps, test_eps, output_dir / f"iter{it}")
        if it == iterations:
            break
        predictor = StreamingPredictor(run.model)
        calibration = calibrate(predictor, training_inputs(run.model.metadata))
        metrics = []
        seeds = list(range(seed + it * episodes, seed + (it + 1) * episodes))
        for s in seeds:
            env = make_env(task, s)
            assistant = Assistant.build(predictor, env, safety, calibration)
            episode = run_episode(
                env, make_operator(env, s), assistant, max_steps=max_steps, keep_observations=True
            )
            env.close()
            metrics.append(EpisodeMetrics.of(episode))
            aggregated.append(list(labelled_frames(episode, task)))
        summary = summarise(metrics)
        record["iterations"].append(
            {
                "iteration": it,
                "seeds": seeds,
                "train_episodes": len(eps),
                "successes": summary["successes"],
                "episodes": summary["episodes"],
                "test_rmse": run.metrics.get("test", {}),
            }
        )
        log(
            f"iteration {it}: model on {len(eps)} episodes, success "
            f"{summary['successes']}/{summary['episodes']} on seeds {seeds[0]}..{seeds[-1]}"
        )
    final = output_dir / "final"
    if final.exists():
        shutil.rmtree(final)
    shutil.copytree(output_dir / f"iter{iterations}", final)
    record["final_train_episodes"] = len(eps)
    (output_dir / "dagger.json").write_text(json.dumps(record, indent=1, default=float))
    return record


@dataclass
class DaggerOptions:
    """Options of ``python -m torch_it2pf.assist.dagger``.

    Attributes:
        task: the simulated task.
        config: an it2pf-train config (dataset, inputs, frame, context, outputs, model).
        iterations: aggregation iterations (>= 1).
        episodes: assisted episodes per iteration (>= 1).
        seed: first aggregation seed (keep them apart from the evaluation seeds).
        output_dir: where each iteration's dataset and model go.
        safety_config: JSON file of SafetyConfig fields.
        max_steps: cap on assisted steps per episode.
    """

    task: str = ""
    config: str = ""
    iterations: int = 3
    episodes: int = 8
    seed: int = 5000
    output_dir: str = ""
    safety_config: str | None = None
    max_steps: int | None = None

    def __post_init__(self) -> None:
        check_choice("--task", self.task, TASKS)
        if not self.config or not self.output_dir:
            raise ValueError("give --config (an it2pf-train config) and --output_dir")


def main(argv: list[str] | None = None) -> int:
    """``python -m torch_it2pf.assist.dagger --task T --config C [...]`` (module docstring)."""
    from torch_it2pf.training.command_line import run_options_cli

    prog, about = "python -m torch_it2pf.assist.dagger", __doc__.split("\n")[0]
    return run_options_cli(DaggerOptions, argv, prog, about, _dagger, options_file=False)


def _dagger(options: DaggerOptions, argv: list[str]) -> None:
    from torch_it2pf.training.overrides import load_config_file

    quiet_recording_notices()

    safety = SafetyConfig(
        **(json.loads(Path(options.safety_config).read_text()) if options.safety_config else {})
    )
    output_dir = Path(options.output_dir)
    record = run_dagger(
        options.task,
        load_config_file(options.config),
        options.iterations,
        options.episodes,
        options.seed,
        output_dir,
        safety,
        max_steps=options.max_steps,
    )
    record["command"] = "python -m torch_it2pf.assist.dagger " + " ".join(argv)
    (output_dir / "dagger.json").write_text(json.dumps(record, indent=1, default=float))
    print(f"wrote {output_dir / 'final' / 'checkpoint'} and {output_dir / 'dagger.json'}")


if __name__ == "__main__":
    raise SystemExit(main())
