"""Cross-operator benchmark: train on one operator's episodes, test on another's.

A recipe (``trainers/cross_operator.json``) lists splits of two kinds:

* ``synthetic``: the coupled-limb benchmark (:mod:`torch_it2pf.synthetic`) recorded by one
  operator profile for training and another for testing (``"train": {"profile", "episodes",
  "samples", "seed"}``, same for ``"test"``); one episode of about 8 s is the one-demonstration
  case;
* ``lerobot``: a LeRobot dataset on disk whose episodes come from different operators
  (``"root"``, ``"input"``, ``"output"`` feature selections, ``"train_episodes"``,
  ``"test_episodes"``);
* ``mujoco``: episodes of a MuJoCo task recorded on the fly by the scripted operator with one
  profile (:data:`torch_it2pf.sim.operators.PROFILES`) for training and another for testing
  (``"task"``, ``"input"``, ``"output"``, ``"train": {"profile", "episodes", "seed"}``, same
  for ``"test"``): the frames ``it2pf-record --task TASK --profile PROFILE --seed SEED
  --episodes N`` would write, so a split is deterministic; every episode must succeed.

Every registry model of ``"models"`` is fitted at its defaults on the training part only (no
choice reads the test part) and scored by the mean of the per-axis RMSEs on the test part, next
to the training-mean predictor. ``results.json`` holds, per split, every score and how far each
model's predictions leave the training output range (``output_excess``, the largest excess in
fractions of the range's span, negative when they stay inside), and a
``summary``: ``geomean_ratio_vs_nn`` (GP-IT2PFL / network RMSE, geometric mean over splits),
``worse_than_mean`` (splits where GP-IT2PFL loses to the training mean), ``max_output_excess``,
``geomean_ratio_it2_vs_type1`` (each where its models are in the recipe) and
``worse_than_mean_by_model``. ``"splits"`` may name another recipe file instead, whose splits
are then scored with this recipe's models (an ablation beside the main table). Splits run as
Ray tasks from the command line (:mod:`torch_it2pf.parallel`: a local Ray by default,
``--ray.address`` or ``RAY_ADDRESS`` for a cluster, ``--ray.off`` serial).
"""

import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from torch_it2pf.data.selection import resolve_selection, select_columns
from torch_it2pf.data.source import LeRobotSource
from torch_it2pf.metrics import mean_axis_rmse
from torch_it2pf.parallel import RayConfig, parallel_map
from torch_it2pf.registry import make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark
from torch_it2pf.training.command_line import ParallelRecipeOptions, run_recipe_cli

__all__ = ["load_split", "run_cross_operator", "summarise"]

Part = tuple[np.ndarray, np.ndarray, np.ndarray]  # x (N, n), y (N, p), episode (N,)


def _synthetic_part(spec: dict) -> tuple[Part, float]:
    data = make_coupled_limb_benchmark(
        n_episodes=int(spec["episodes"]),
        samples_per_episode=int(spec.get("samples", 1000)),
        seed=int(spec["seed"]),
        profile=spec["profile"],
    )
    return (data.x.numpy(), data.y.numpy(), data.episode_index.numpy()), data.dt


def _lerobot_parts(spec: dict) -> tuple[Part, Part, float]:
    source = LeRobotSource(spec["root"])
    inputs = resolve_selection(spec["input"], source.features)
    outputs = resolve_selection(spec["output"], source.features)
    columns = source.read(sorted({s.key for s in (*inputs, *outputs)}))
    x, y = select_columns(columns, inputs), select_columns(columns, outputs)
    episode = np.zeros(source.n_frames, dtype=np.int64)
    for segment in source.episodes:
        episode[segment.start : segment.stop] = segment.episode

    def part(episodes: list[int]) -> Part:
        rows = np.isin(episode, episodes)
        if not rows.any():
            raise ValueError(f"{spec['root']} has no episodes {episodes}")
        return x[rows], y[rows], episode[rows]

    return part(spec["train_episodes"]), part(spec["test_episodes"]), 1.0 / source.fps


def _mujoco_part(spec: dict, part: dict) -> tuple[Part, float]:
    from torch_it2pf.data.recording import FPS, record_columns  # loads the simulator

    columns, episode, features, stats = record_columns(
        spec["task"], part["profile"], int(part["seed"]), int(part["episodes"])
    )
    failed = [i for i, s in enumerate(stats) if not s.success]
    if failed:
        raise ValueError(
            f"{spec['task']} profile {part['profile']!r} seed {part['seed']}: episodes {failed} "
            "did not succeed; a split needs successful demonstrations"
        )
    inputs = resolve_selection(spec["input"], features)
    outputs = resolve_selection(spec["output"], features)
    x, y = select_columns(columns, inputs), select_columns(columns, outputs)
    return (x, y, episode), 1.0 / FPS


def load_split(spec: dict) -> tuple[Part, Part, float]:
    """``(train, test, dt)`` of one split of the recipe (see the module docstring)."""
    if spec["kind"] == "synthetic":
        (train, dt), (test, _) = _synthetic_part(spec["train"]), _synthetic_part(spec["test"])
        return train, test, dt
    if spec["kind"] == "lerobot":
        return _lerobot_parts(spec)
    if spec["kind"] == "mujoco":
        (train, dt), (test, _) = _mujoco_part(spec, spec["train"]), _mujoco_part(spec, spec["test"])
        return train, test, dt
    raise ValueError(f"unknown split kind {spec['kind']!r}; valid: synthetic, lerobot, mujoco")


def _score_split(job: tuple[dict, dict[str, dict]]) -> dict:
    """One split ``(spec, models)``: every model fitted on its training part, scored on its
    test part."""
    spec, models = job
    train, test, dt = load_split(spec)
    (x, y, episode), (x_test, y_test, episode_test) = train, test
    mean = np.repeat(y.mean(0, keepdims=True), len(y_test), 0)
    scores = {"training mean": mean_axis_rmse(y_test, mean)}
    seconds, excess = {}, {}
    span = np.maximum(y.max(0) - y.min(0), np.finfo(np.float64).tiny)
    for label, options in models.items():
        options = dict(options)
        name = options.pop("name")
        start = time.perf_counter()
        model = make_model(name, **options).fit(x, y, dt, episode)
        pred = model.predict(x_test, dt, episode_test).numpy()
        seconds[label] = time.perf_counter() - start
        scores[label] = mean_axis_rmse(y_test, pred)
        excess[label] = float(np.max(np.maximum(pred - y.max(0), y.min(0) - pred) / span))
    return {
        "rmse": scores,
        "output_excess": excess,
        "seconds": seconds,
        "n_train": int(len(x)),
        "n_test": int(len(x_test)),
    }


def _geomean(values: list[float]) -> float:
    return float(math.exp(np.mean(np.log(values))))


def summarise(
    splits: dict[str, dict],
    gp: str = "GP-IT2PFL",
    nn: str = "Neural network",
    type1: str = "type-1 PFL",
) -> dict:
    """The recipe's ``summary`` from its per-split results (see the module docstring)."""
    rows = list(splits.values())
    labels = [label for label in rows[0]["rmse"] if label != "training mean"]
    worse = {
        label: sum(r["rmse"][label] > r["rmse"]["training mean"] for r in rows) for label in labels
    }
    summary: dict = {}
    if gp in labels:
        if nn in labels:
            summary["geomean_ratio_vs_nn"] = _geomean([r["rmse"][gp] / r["rmse"][nn] for r in rows])
        summary["worse_than_mean"] = worse[gp]
        summary["max_output_excess"] = max(r["output_excess"][gp] for r in rows)
        if type1 in labels:
            summary["geomean_ratio_it2_vs_type1"] = _geomean(
                [r["rmse"][gp] / r["rmse"][type1] for r in rows]
            )
    summary["splits"] = len(rows)
    summary["worse_than_mean_by_model"] = worse
    return summary


def _markdown(recipe: dict, path: str | Path, splits: dict[str, dict], summary: dict) -> str:
    labels = ["training mean", *recipe["models"]]
    excess = "GP-IT2PFL" if "GP-IT2PFL" in recipe["models"] else labels[-1]
    lines = [
        f"# {recipe['experiment']}",
        "",
        recipe.get("description", ""),
        "",
        "Mean of the per-axis RMSEs on the test operator (output units); regenerate with "
        f"`python -m torch_it2pf.training.cross_operator {path}`.",
        "",
        "| split | " + " | ".join(labels) + f" | {excess} output excess |",
        "|---" * (len(labels) + 2) + "|",
    ]
    for name, row in splits.items():
        best = min(row["rmse"][label] for label in labels)
        cells = [
            f"**{row['rmse'][label]:.4f}**"
            if row["rmse"][label] == best
            else f"{row['rmse'][label]:.4f}"
            for label in labels
        ]
        lines.append(
            f"| {name} | " + " | ".join(cells) + f" | {row['output_excess'][excess]:.2f} |"
        )
    lines += [
        "",
        "Summary: "
        + ", ".join(
            f"`{k}` = {v:.3f}" if isinstance(v, float) else f"`{k}` = {v}"
            for k, v in summary.items()
            if not isinstance(v, dict)
        ),
        "",
        "Splits where a model loses to the training mean: "
        + ", ".join(f"{k} {v}" for k, v in summary["worse_than_mean_by_model"].items()),
        "",
    ]
    return "\n".join(lines)


def run_cross_operator(
    path: str | Path, output_dir: str | None = None, log=print, ray: RayConfig | None = None
) -> dict:
    """Runs a cross-operator recipe; writes ``results.json`` and ``results.md``; returns both.

    Each split is one task of :func:`~torch_it2pf.parallel.parallel_map` (``ray``; default
    serial); the scores do not depend on where they ran (``seconds`` does).
    """
    recipe = json.loads(Path(path).read_text())
    if isinstance(recipe["splits"], str):  # another recipe's splits, scored with these models
        recipe["splits"] = json.loads(Path(recipe["splits"]).read_text())["splits"]
    out = Path(output_dir or recipe["output_dir"])
    out.mkdir(parents=True, exist_ok=True)
    names = list(recipe["splits"])
    scored = parallel_map(
        _score_split,
        [(recipe["splits"][n], recipe["models"]) for n in names],
        ray or RayConfig(off=True, threads=torch.get_num_threads()),
    )
    splits = dict(zip(names, scored, strict=True))
    for name in names:
        log(f"{name}: " + ", ".join(f"{k} {v:.4f}" for k, v in splits[name]["rmse"].items()))
    summary = summarise(splits)
    results = {
        "experiment": recipe["experiment"],
        "splits": splits,
        "summary": summary,
        "torch_threads": torch.get_num_threads(),
    }
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    (out / "results.md").write_text(_markdown(recipe, path, splits, summary))
    log(f"summary: {summary}\nwrote {out / 'results.json'} and {out / 'results.md'}")
    return results


def _run(options: ParallelRecipeOptions) -> None:
    torch.set_num_threads(options.ray.threads)
    run_cross_operator(options.recipe, options.output_dir, ray=options.ray)


def main(argv: list[str] | None = None) -> int:
    """``python -m torch_it2pf.training.cross_operator RECIPE [--output_dir DIR] [--ray.*]``
    (``--ray.threads``: torch threads per split, default 1)."""
    return run_recipe_cli(
        ParallelRecipeOptions,
        argv,
        "python -m torch_it2pf.training.cross_operator",
        __doc__.splitlines()[0],
        _run,
    )


if __name__ == "__main__":
    raise SystemExit(main())
