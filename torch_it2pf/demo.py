"""The main job on a small built-in default: ``python -m torch_it2pf.demo`` (``make demo``).

Generates the synthetic coupled-limb benchmark (:mod:`torch_it2pf.synthetic`), fits GP-IT2PFL,
its ablations and the Table I baselines on the training episodes, and prints the held-out RMSE
table (written as markdown and JSON to ``--output``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from torch_it2pf.metrics import mean_fou_width, regression_metrics, results_json, results_table
from torch_it2pf.registry import MODEL_NAMES, make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark

__all__ = ["main", "run_synthetic_benchmark"]

# Demo-sized settings: the GP baseline's exact fit is cubic in its training subset.
_OVERRIDES = {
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=Path("outputs/demo"))
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--samples", type=int, default=1000, help="samples per episode")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1: the small sequential ops of these "
        "fits run fastest on one thread, see README 'Speed')",
    )
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    rows = run_synthetic_benchmark(args.episodes, args.samples, args.seed)
    axes = ("x", "y", "z")
    table = results_table(rows, axes=axes)
    print("\nHeld-out RMSE (m; mean_axis_rmse is Table I's average of x, y, z):\n")
    print(table)
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "synthetic_table.md").write_text(table + "\n")
    (args.output / "synthetic_table.json").write_text(
        json.dumps(results_json(rows, axes=axes), indent=2)
    )
    print(f"\nwritten to {args.output}/synthetic_table.{{md,json}}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
