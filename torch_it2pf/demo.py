"""The main job on a small built-in default: ``python -m torch_it2pf.demo`` (``make demo``).

Records a small LeRobot dataset of the ball task with the scripted two-limb operator in MuJoCo
(``it2pf-record``), trains GP-IT2PFL, the neural network and GP regression on all but its last
episode (``it2pf-train``'s :func:`~torch_it2pf.training.train`), evaluates them on that held-out
episode and prints the table (also written as markdown and JSON to ``--output``). A recording
already in ``--output`` from the same settings is reused. ``--synthetic`` runs the synthetic
coupled-limb benchmark of every registry model instead (:mod:`torch_it2pf.synthetic`).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from torch_it2pf._validation import check_at_least
from torch_it2pf.metrics import mean_fou_width, regression_metrics, results_json, results_table
from torch_it2pf.registry import MODEL_NAMES, make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark
from torch_it2pf.training.command_line import parse_args, run_cli

__all__ = ["DemoOptions", "main", "run_recorded_demo", "run_synthetic_benchmark"]

#: The models the recorded demo compares (Table I's three).
DEMO_MODELS = ("gp_it2pfl", "neural_network", "gp_regression")

# Demo-sized settings: the GP baseline's exact fit is cubic in its training subset.
_OVERRIDES: dict[str, dict] = {
    "neural_network": {"progress": False},
    "gp_regression": {"max_train_points": 600, "progress": False},
}


def run_synthetic_benchmark(
    n_episodes: int = 8,
    samples_per_episode: int = 1000,
    seed: int = 0,
    models: tuple[str, ...] = MODEL_NAMES,
) -> dict:
    """Fits every model on the training episodes and scores it on the held-out ones.

    Returns:
        ``{model: {"rmse_x", ..., "mean_axis_rmse", "rmse_eq24", "fit_s"[, "fou_width"]}}``.
    """
    data = make_coupled_limb_benchmark(
        n_episodes=n_episodes, samples_per_episode=samples_per_episode, seed=seed
    )
    train, test = data.split()
    held_out = test.episodes
    print(
        f"Synthetic coupled-limb benchmark: {n_episodes} episodes x {samples_per_episode} "
        f"samples; fitted on episodes {train.episodes}, the last {len(held_out)} "
        f"({held_out}) held out",
        flush=True,
    )
    rows: dict[str, dict] = {}
    for name in models:
        model = make_model(name, **_OVERRIDES.get(name, {}))
        start = time.perf_counter()
        model.fit(train.x, train.y, data.dt, train.episode_index)
        fit_s = time.perf_counter() - start
        out = model.predict(test.x, data.dt, test.episode_index, details=True)
        pred = out.y
        row = regression_metrics(test.y, pred, axes=tuple(data.output_names))
        row["fit_s"] = fit_s
        if model.has_interval and name != "linear_tsk" and model.config.membership == "gp":
            row["fou_width"] = mean_fou_width(out.firing_lower, out.firing_upper)
        rows[name] = row
        print(
            f"  {name:16s} mean-axis RMSE {row['mean_axis_rmse']:.4f}  ({fit_s:.1f} s)", flush=True
        )
    return rows


@dataclass
class DemoOptions:
    """Options of ``python -m torch_it2pf.demo``.

    Attributes:
        output: directory of the recording, the training runs and the results table.
        task: simulated task recorded (ball, block, conveyor or peg_transfer).
        episodes: episodes recorded (>= 2); the last is held out as the test episode.
        seed: seed of the recorded placements and operator.
        synthetic: run the synthetic coupled-limb benchmark of every registry model instead.
        synthetic_episodes: episodes of the synthetic benchmark (the last 2 held out).
        samples: samples per synthetic episode.
        threads: torch CPU threads (1: the small sequential ops of these fits run fastest).
    """

    output: str = "outputs/demo"
    task: str = "ball"
    episodes: int = 4
    seed: int = 7
    synthetic: bool = False
    synthetic_episodes: int = 8
    samples: int = 1000
    threads: int = 1

    def __post_init__(self) -> None:
        if self.episodes < 2:
            raise ValueError(f"--episodes must be >= 2 (one is held out), got {self.episodes}")
        check_at_least("--threads", self.threads, 1)


def _recording(options: DemoOptions, out: Path) -> Path:
    """The dataset directory, recorded by ``it2pf-record`` unless this run recorded it before."""
    from torch_it2pf.cli.record import main as record

    root = out / f"{options.task}_seed{options.seed}_{options.episodes}ep"
    if (root / "meta" / "info.json").is_file():
        print(f"reusing the recording in {root}", flush=True)
        return root
    if root.exists():
        raise ValueError(f"{root} holds an incomplete recording; remove it and run again")
    args = ["--task", options.task, "--episodes", str(options.episodes)]
    if record([*args, "--seed", str(options.seed), "--root", str(root)]) != 0:
        raise ValueError(f"recording {options.task} failed")
    return root


def run_recorded_demo(options: DemoOptions) -> dict:
    """Record, train each of :data:`DEMO_MODELS`, evaluate on the held-out episode.

    Returns:
        ``{model: {"rmse_x", ..., "mean_axis_rmse", "fit_s"}}`` on the test episode.
    """
    from torch_it2pf.training import DatasetConfig, ModelConfig, SplitConfig, TrainConfig, train
    from torch_it2pf.training.prepared import prepare_data

    out = Path(options.output)
    root = _recording(options, out)
    base = TrainConfig(
        dataset=DatasetConfig(root=str(root), repo_id=f"torch-it2pf/{options.task}"),
        input=["observation.leader_ee"],
        output=["observation.follower_ee"],
        split=SplitConfig(test_episodes=[options.episodes - 1]),
        plots=False,
        progress=False,
        overwrite=True,
    )
    data = prepare_data(base)
    print(
        f"trained on episodes {data.split.episodes('train')}, tested on episode "
        f"{data.split.episodes('test')} ({len(data.part('train'))} / {len(data.part('test'))} "
        "samples)",
        flush=True,
    )
    rows: dict[str, dict] = {}
    for name in DEMO_MODELS:
        config = dataclasses.replace(
            base,
            model=ModelConfig(name, dict(_OVERRIDES.get(name, {}))),
            output_dir=str(out / "runs" / name),
        )
        start = time.perf_counter()
        result = train(config, log=lambda line: None, data=data)
        rows[name] = {**result.metrics["test"], "fit_s": time.perf_counter() - start}
        print(f"  {name:16s} test mean-axis RMSE {rows[name]['mean_axis_rmse']:.4f}", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m torch_it2pf.demo``; returns the exit status."""
    argv = sys.argv[1:] if argv is None else argv

    def run() -> int:
        options = parse_args(
            DemoOptions, argv, "python -m torch_it2pf.demo", __doc__.split("\n")[0]
        )
        torch.set_num_threads(options.threads)
        if options.synthetic:
            rows = run_synthetic_benchmark(options.synthetic_episodes, options.samples, 0)
            name, what = "synthetic_table", "Held-out RMSE"
        else:
            rows = run_recorded_demo(options)
            name, what = "demo_table", f"RMSE on the held-out {options.task} episode"
        axes = ("x", "y", "z")
        table = results_table(rows, axes=axes)
        print(f"\n{what} (m; mean_axis_rmse is Table I's average of x, y, z):\n")
        print(table)
        out = Path(options.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{name}.md").write_text(table + "\n")
        (out / f"{name}.json").write_text(json.dumps(results_json(rows, axes=axes), indent=2))
        print(f"\nwritten to {out}/{name}.{{md,json}}")
        return 0

    return run_cli(run)


if __name__ == "__main__":
    raise SystemExit(main())
