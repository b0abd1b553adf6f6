"""Leave-one-episode-out cross-validation of model configurations across datasets.

How the model defaults were chosen, and how a user compares settings on their own data without
touching a test split. A recipe (``trainers/defaults_cv.json``) names the tasks (datasets with
``root``, ``repo_id`` and optional ``input`` / ``output`` that override the recipe's), the
input/output selections and the candidate models (registry names with config overrides). For
every task and candidate, each episode in turn is held out, the model is fitted on the others
and scored on it; the score of a candidate on a task is the mean over held-out episodes of the
mean axis RMSE (Table I's metric). A task's ``exclude_episodes`` (the episodes a results table
tests on) take no part at all: they are neither fitted on nor held out, so a choice made here
never sees them. A fold whose training episodes hold a constant input (a start-of-episode
context they share) is skipped for every candidate and listed. :func:`run_cross_validation`
writes ``results.md`` (tasks by candidates, the best per task in bold, and the spread over
folds) and ``results.json`` (every fold's metrics) into the recipe's ``output_dir``. Folds
and candidates run as Ray tasks (:mod:`torch_it2pf.parallel`): a local Ray by default,
``--ray.address`` (or ``RAY_ADDRESS``) joins a cluster, ``--ray.off`` runs serially, with the
same numbers. Run::

    python -m torch_it2pf.training.cross_validation trainers/defaults_cv.json [--ray.off]
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from torch_it2pf.data.splits import split_dataset
from torch_it2pf.parallel import RayConfig, parallel_map
from torch_it2pf.training.command_line import ParallelRecipeOptions, run_recipe_cli
from torch_it2pf.training.config import DataConfig, DatasetConfig, ModelConfig
from torch_it2pf.training.evaluation import part_metrics
from torch_it2pf.training.overrides import load_config_file
from torch_it2pf.training.prepared import PreparedData, prepare_data
from torch_it2pf.training.trainer import fit_model, write_json

__all__ = ["cross_validate", "main", "run_cross_validation"]

_KEYS = {"experiment", "description", "output_dir", "input", "output", "tasks", "models"}


def _episodes(data: PreparedData, exclude: tuple[int, ...]) -> list[int]:
    episodes = [s.episode for s in data.source.episodes if s.episode not in exclude]
    if len(episodes) < 2:
        raise ValueError(
            f"{data.source.root}: leave-one-episode-out needs >= 2 episodes, "
            f"the dataset has {len(episodes)}"
        )
    return episodes


def _fold_data(data: PreparedData, episodes: list[int], held_out: int) -> PreparedData:
    """``data`` split to train on ``episodes`` but ``held_out`` and test on ``held_out``."""
    split = split_dataset(
        data.source.episodes,
        data.fps,
        train_episodes=[e for e in episodes if e != held_out],
        test_episodes=[held_out],
    )
    return data.with_split(split)


def _held_out_episodes(
    data: PreparedData, episodes: list[int], log: Callable[[str], None]
) -> tuple[list[int], dict[int, list[str]]]:
    """The episodes whose fold can be fitted, and the skipped ones with their constant inputs.

    A fold whose training episodes share a start-of-episode context value has a constant input
    column; it is skipped (as in :func:`~torch_it2pf.training.selection.select_model`) for every
    candidate alike, so the candidates' scores stay comparable.

    Raises:
        ValueError: when every fold has a constant input, naming the columns.
    """
    held_out, skipped = [], {}
    for episode in episodes:
        constant = _fold_data(data, episodes, episode).constant_inputs()
        if constant:
            skipped[episode] = constant
            log(f"{data.source.root}: skipping held-out episode {episode}: {constant} constant")
        else:
            held_out.append(episode)
    if not held_out:
        names = sorted({name for names in skipped.values() for name in names})
        raise ValueError(
            f"{data.source.root}: input(s) {names} are constant in the training episodes of "
            "every leave-one-episode-out fold; a context feature that does not vary between "
            "episodes cannot be fitted: record more episodes or drop the input"
        )
    return held_out, skipped


def _fold(job: tuple[PreparedData, ModelConfig, list[int], int]) -> dict:
    """One fold: fit ``spec`` on every episode but ``held_out``, score it on ``held_out``."""
    data, spec, episodes, held_out = job
    fold = _fold_data(data, episodes, held_out)
    model = fit_model(spec, fold, progress=False)
    metrics = part_metrics(model, fold.part("test"), fold.dt, fold.output_names)
    return {"episode": held_out, **metrics}


def cross_validate(
    data: PreparedData,
    spec: ModelConfig,
    exclude: tuple[int, ...] = (),
    ray: RayConfig | None = None,
    log: Callable[[str], None] = print,
) -> list[dict]:
    """Leave-one-episode-out scores of one candidate on one dataset.

    Args:
        data: a prepared dataset with at least two episodes (its own split is ignored).
        spec: registry model name and config overrides.
        exclude: episodes left out of every fold (neither fitted on nor scored).
        ray: where the folds run (:func:`~torch_it2pf.parallel.parallel_map`; default serial).
        log: where a skipped fold (a constant input in its training episodes) is reported.

    Returns:
        one dict per held-out episode whose fold can be fitted:
        ``{"episode": e, **part_metrics on episode e}``.
    """
    episodes = _episodes(data, exclude)
    held_out, _ = _held_out_episodes(data, episodes, log)
    return parallel_map(
        _fold, [(data, spec, episodes, e) for e in held_out], ray or RayConfig(off=True)
    )


def _markdown(recipe: dict, tasks: dict) -> str:
    labels = list(next(iter(tasks.values()))["candidates"])
    lines = [
        f"# {recipe.get('experiment', 'cross-validation')}",
        "",
        recipe.get("description", ""),
        "",
        "Mean axis RMSE (Table I's metric, output units) averaged over the held-out "
        "episodes, leave one episode out; best per task in bold; `(+- s)` is the standard "
        "deviation over folds.",
        "",
        "| task | " + " | ".join(labels) + " |",
        "|---" * (len(labels) + 1) + "|",
    ]
    for task, entry in tasks.items():
        scores = {c: entry["candidates"][c]["mean_axis_rmse"] for c in labels}
        best = min(scores, key=scores.get)
        cells = []
        for c in labels:
            cell = f"{scores[c]:.4g} (+- {entry['candidates'][c]['fold_std']:.2g})"
            cells.append(f"**{cell}**" if c == best else cell)
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    lines += ["", "Candidates (registry name and overrides):", ""]
    lines += [f"- {label}: `{json.dumps(spec)}`" for label, spec in recipe["models"].items()]
    lines += ["", "Datasets:", ""]
    lines += [f"- {task}: {entry['dataset']}" for task, entry in tasks.items()]
    skipped = {
        task: entry["skipped_folds"] for task, entry in tasks.items() if entry["skipped_folds"]
    }
    if skipped:
        lines += ["", "Folds skipped (inputs constant in their training episodes):", ""]
        lines += [
            f"- {task}: held-out episode(s) {sorted(map(int, s))}" for task, s in skipped.items()
        ]
    return "\n".join(lines) + "\n"


def run_cross_validation(
    path: str | Path, output_dir: str | None = None, log=print, ray: RayConfig | None = None
) -> dict:
    """Runs the recipe at ``path`` (module docstring) and writes its results.

    Every (candidate, fold) of a task is one task of :func:`~torch_it2pf.parallel.parallel_map`
    (``ray``: default serial here; the command line's default is a local Ray); the results do
    not depend on where they ran. Tasks whose dataset directory does not exist are skipped with
    a message.
    """
    recipe = load_config_file(path)
    unknown = sorted(set(recipe) - _KEYS)
    if unknown:
        raise ValueError(f"recipe {path} has unknown key(s) {unknown}; valid: {sorted(_KEYS)}")
    for key in ("tasks", "models"):
        if key not in recipe:
            raise ValueError(f"recipe {path} lacks {key!r}")
    out = Path(output_dir or recipe.get("output_dir", f"outputs/{Path(path).stem}"))
    tasks = {}
    for label, task in recipe["tasks"].items():
        if not Path(task["root"]).exists():
            log(f"[{label}] skipped: {task['root']} does not exist")
            continue
        data = prepare_data(
            DataConfig(
                dataset=DatasetConfig(task["root"], task.get("repo_id")),
                input=task.get("input", recipe.get("input")),
                output=task.get("output", recipe.get("output")),
            )
        )
        exclude = tuple(int(e) for e in task.get("exclude_episodes", ()))
        episodes = _episodes(data, exclude)
        held_out, skipped = _held_out_episodes(data, episodes, log)
        specs = {}
        for name, spec in recipe["models"].items():
            spec = dict(spec)
            specs[name] = ModelConfig(spec.pop("name"), spec)
        log(f"[{label}] {len(specs)} candidate(s) x {len(held_out)} fold(s)")
        # every fold of every candidate is one independent task
        jobs = [(data, spec, episodes, e) for spec in specs.values() for e in held_out]
        results = iter(parallel_map(_fold, jobs, ray or RayConfig(off=True)))
        candidates = {}
        for name in specs:
            folds = [next(results) for _ in held_out]
            scores = np.array([f["mean_axis_rmse"] for f in folds])
            candidates[name] = {
                "mean_axis_rmse": float(scores.mean()),
                "fold_std": float(scores.std()),
                "folds": folds,
            }
        tasks[label] = {
            "dataset": data.source.describe(),
            "candidates": candidates,
            "excluded_episodes": list(exclude),
            "skipped_folds": {str(e): names for e, names in skipped.items()},
        }
    if not tasks:
        raise ValueError(f"recipe {path}: none of its datasets exists")
    write_json(out / "results.json", {"recipe": str(path), "tasks": tasks})
    (out / "results.md").write_text(_markdown(recipe, tasks))
    log((out / "results.md").read_text())
    return tasks


def main(argv: list[str] | None = None) -> int:
    """``python -m torch_it2pf.training.cross_validation RECIPE [--output-dir DIR]``."""
    return run_recipe_cli(
        ParallelRecipeOptions,
        argv,
        "python -m torch_it2pf.training.cross_validation",
        "Leave-one-episode-out cross-validation.",
        lambda o: run_cross_validation(o.recipe, o.output_dir, ray=o.ray),
    )


if __name__ == "__main__":
    sys.exit(main())
