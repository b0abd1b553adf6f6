"""The paper's experiments as recipes: Table I (hand-foot tasks) and peg transfer (Fig. 6).

A recipe (``trainers/*.json``) names the tasks (datasets, each with an optional ``split`` that
overrides the recipe's), the input/output selections, the split,
the models (registry names with config overrides, and an optional ``select`` block: candidates
chosen by validation inside the training episodes, :mod:`torch_it2pf.training.selection`) and
the tuned variants (``it2pf-tune`` options
plus ``from``, the model whose checkpoint is tuned); optionally the handover measurement of the
peg-transfer experiment. :func:`run_recipe` trains every model on every task, tunes, evaluates on
the test episodes and writes into the recipe's ``output_dir``: ``results.md`` (the summary table,
tasks by models, mean axis RMSE as in Table I, then per-task tables per axis with angles in
degrees and, with ``handover``, the opening-time table), ``results.json`` and ``figures/`` (FOU
per rule and actual vs predicted per task); each run's own outputs (checkpoints, metrics, tuning
reports) go to ``runs_dir`` (default ``outputs/experiments/<recipe name>``). Run::

    python -m torch_it2pf.training.experiments trainers/table1_hand_foot.json
    python -m torch_it2pf.training.experiments trainers/peg_transfer.json
"""

from __future__ import annotations

import sys
from pathlib import Path

from torch_it2pf.training.command_line import RecipeOptions, run_recipe_cli
from torch_it2pf.training.config import (
    DatasetConfig,
    ModelConfig,
    SelectConfig,
    SplitConfig,
    TrainConfig,
    TuneConfig,
)
from torch_it2pf.training.evaluation import comparison_table, predict_part
from torch_it2pf.training.handover import HOLD_S, handover_timing
from torch_it2pf.training.overrides import build_config, load_config_file
from torch_it2pf.training.prepared import Part, PreparedData
from torch_it2pf.training.trainer import slug, train, write_json, write_plots
from torch_it2pf.training.tuner import tune

__all__ = ["main", "run_recipe"]

_KEYS = {
    "experiment",
    "description",
    "output_dir",
    "runs_dir",
    "input",
    "output",
    "split",
    "tasks",
    "models",
    "tuned",
    "handover",
}


def _handover_rows(
    models: dict, data: PreparedData, axis: str, threshold: float | None, hold_s: float
) -> dict:
    names = data.output_names
    if axis not in names:
        raise ValueError(f"handover axis {axis!r} is not an output; outputs are {names}")
    k = names.index(axis)
    train_theta = data.part("train").y[:, k]
    level = 0.5 * (train_theta.min() + train_theta.max()) if threshold is None else threshold
    test = data.part("test")
    rows: dict = {"threshold_rad": float(level), "hold_s": hold_s, "episodes": {}}
    for piece, segment in zip(test.pieces(), test.segments, strict=True):
        episode = {}
        for label, model in models.items():
            sub = Part(test.x[piece], test.y[piece], test.episode_index[piece], (segment,))
            episode[label] = handover_timing(
                test.y[piece, k], predict_part(model, sub, data.dt)[0][:, k], level, data.dt, hold_s
            )
        rows["episodes"][str(segment.episode)] = episode
    return rows


def _task(label: str, task: dict, recipe: dict, out: Path, runs_dir: Path, log) -> dict:
    split = build_config(
        SplitConfig, {**recipe.get("split", {}), **task.get("split", {})}, "split."
    )
    runs, models, data = {}, {}, None
    for name, spec in recipe["models"].items():
        spec = dict(spec)
        select = spec.pop("select", None)
        config = TrainConfig(
            dataset=DatasetConfig(task["root"], task.get("repo_id")),
            input=recipe["input"],
            output=recipe["output"],
            split=split,
            model=ModelConfig(spec.pop("name"), spec),
            plots=False,
            output_dir=str(runs_dir / slug(label) / slug(name)),
            select=None if select is None else SelectConfig(**select),
        )
        log(f"[{label}] training {name}")
        runs[name] = train(config, log=lambda _m: None, data=data)
        models[name], data = runs[name].model, runs[name].data
    results = {name: run.metrics["test"] for name, run in runs.items()}
    selections = {
        name: run.metrics["selection"]["chosen"]
        for name, run in runs.items()
        if "selection" in run.metrics
    }
    for name, spec in recipe.get("tuned", {}).items():
        spec = dict(spec)
        source = spec.pop("from")
        log(f"[{label}] tuning {source} -> {name}")
        tuned = tune(
            TuneConfig(
                checkpoint=str(runs[source].checkpoint),
                plots=False,
                output_dir=str(runs_dir / slug(label) / slug(name)),
                progress=False,
                **spec,
            ),
            log=lambda _m: None,
            data=data,
        )
        results[name] = tuned.report["after"]["test"]
        models[name] = tuned.model
    figures = write_plots(models, data, out / "figures" / slug(label))
    entry = {
        "dataset": data.source.describe(),
        "split": data.split.describe(data.fps),
        "output_names": data.output_names,
        "results": results,
        "selections": selections,
        "figures": [str(f.relative_to(out)) for f in figures],
    }
    if "handover" in recipe:
        ho = recipe["handover"]
        entry["handover"] = _handover_rows(
            models, data, ho.get("axis", "theta"), ho.get("threshold"), ho.get("hold_s", HOLD_S)
        )
    return entry


def _markdown(recipe: dict, tasks: dict) -> str:
    models = list(next(iter(tasks.values()))["results"])
    lines = [
        f"# {recipe.get('experiment', 'experiment')}",
        "",
        recipe.get("description", ""),
        "",
        "Mean axis RMSE on the test episodes (Table I's metric, output units):",
        "",
        "| task | " + " | ".join(models) + " |",
        "|---" * (len(models) + 1) + "|",
    ]
    for label, entry in tasks.items():
        cells = [f"{entry['results'][m]['mean_axis_rmse']:.4g}" for m in models]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    for label, entry in tasks.items():
        lines += ["", f"## {label}", "", f"{entry['dataset']}; {entry['split']}.", ""]
        if entry.get("selections"):
            lines += [
                "Chosen inside the training episodes: "
                + "; ".join(f"{m}: {c}" for m, c in entry["selections"].items())
                + ".",
                "",
            ]
        lines += [comparison_table(entry["results"], entry["output_names"])]
        if "handover" in entry:
            ho = entry["handover"]
            lines += [
                "",
                f"Jaw opening time (first rise through {ho['threshold_rad']:.3g} rad "
                f"that stays above it for {ho['hold_s']:g} s), s from the episode start; "
                "difference = predicted - true:",
                "",
                "| episode | true | " + " | ".join(f"{m} (diff)" for m in models) + " |",
                "|---" * (len(models) + 2) + "|",
            ]
            for episode, row in ho["episodes"].items():
                first = next(iter(row.values()))
                cells = [_timing(row[m]) for m in models]
                lines.append(f"| {episode} | {_fmt(first['true_s'])} | " + " | ".join(cells) + " |")
        lines += ["", *(f"![{f}]({f})" for f in entry["figures"])]
    return "\n".join(lines) + "\n"


def _fmt(value: float | None) -> str:
    return "never" if value is None else f"{value:.2f}"


def _timing(cell: dict) -> str:
    diff = cell["difference_s"]
    return f"{_fmt(cell['predicted_s'])} ({'-' if diff is None else f'{diff:+.2f}'})"


def run_recipe(path: str | Path, output_dir: str | None = None, log=print) -> dict:
    """Runs every task of the recipe at ``path`` and writes results and figures (module doc).

    Tasks whose dataset directory does not exist are skipped with a message.
    """
    recipe = load_config_file(path)
    unknown = sorted(set(recipe) - _KEYS)
    if unknown:
        raise ValueError(f"recipe {path} has unknown key(s) {unknown}; valid: {sorted(_KEYS)}")
    for key in ("input", "output", "tasks", "models"):
        if key not in recipe:
            raise ValueError(f"recipe {path} lacks {key!r}")
    out = Path(output_dir or recipe.get("output_dir", f"outputs/{Path(path).stem}"))
    runs = Path(recipe.get("runs_dir", f"outputs/experiments/{Path(path).stem}"))
    tasks = {}
    for label, task in recipe["tasks"].items():
        if not Path(task["root"]).exists():
            log(f"[{label}] skipped: {task['root']} does not exist")
            continue
        tasks[label] = _task(label, task, recipe, out, runs, log)
    if not tasks:
        raise ValueError(f"recipe {path}: none of its datasets exists")
    write_json(out / "results.json", {"recipe": str(path), "tasks": tasks})
    (out / "results.md").write_text(_markdown(recipe, tasks))
    log((out / "results.md").read_text().split("\n## ")[0])
    return tasks


def main(argv: list[str] | None = None) -> int:
    """``python -m torch_it2pf.training.experiments RECIPE [--output-dir DIR]``."""
    return run_recipe_cli(
        RecipeOptions,
        argv,
        "python -m torch_it2pf.training.experiments",
        "Run a paper experiment recipe.",
        lambda o: run_recipe(o.recipe, o.output_dir),
    )


if __name__ == "__main__":
    sys.exit(main())
