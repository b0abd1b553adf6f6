"""Task frames, context and aggregation in the closed loop: ``trainers/assist/frames_results``.

For every task given, from its train config ``trainers/assist/<task>.train.json`` (the user
path: ``it2pf-train --config ...`` then ``it2pf-assist``), with the safety layer on:

* ``leader only``: the config without its context, frames and clocks (the config's model);
* ``frame/context``: the config as is, with the other models (GP-IT2PFL, the network, the GP
  regression: whichever the config does not name) when ``--baselines`` is given, each from
  ``<task>.<model>.train.json`` where the task has a setting of that model's own, else under the
  config's settings (the table names the file each row was trained from);
* ``frame/context, tracker 2 mm / 20 ms``: the same checkpoint, the tracker noisy and late, each
  context value the mean of the first 10 readings (chosen on seeds 3000-3009: 10/10 on the ball,
  9/10 with one reading);
* ``frame/context + aggregation``: the final checkpoint of a DAgger run
  (:mod:`torch_it2pf.assist.dagger`, ``--dagger DIR`` holding ``<task>/final/checkpoint``);
* ``reference``: the operator's own second limb.

The seeds are the evaluation seeds; nothing is chosen on them (the configs were chosen on
recorded episodes and aggregation seeds, README). Each seed is a Ray task
(:mod:`torch_it2pf.parallel`: a local Ray by default, ``--ray.address`` joins a cluster,
``--ray.off`` runs serially, with the same numbers); the tables are rewritten after every
driver::

    python -m torch_it2pf.assist.frames_study --tasks ball block --seed 2000 --count 20 \\
        --dagger outputs/dagger
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from torch_it2pf._validation import check_at_least, check_choice
from torch_it2pf.assist.data import training_inputs
from torch_it2pf.assist.experiment import SeedJob, package_versions, run_seed
from torch_it2pf.assist.metrics import paired_success_p, summarise
from torch_it2pf.assist.monitor import calibrate
from torch_it2pf.assist.predictor import StreamingPredictor
from torch_it2pf.assist.safety import SafetyConfig
from torch_it2pf.data.selection import split_top_level
from torch_it2pf.parallel import RayConfig, parallel_map
from torch_it2pf.sim import TASKS, TrackerConfig

__all__ = ["closed_loop", "main"]

NOISY = TrackerConfig(noise=0.002, latency=0.02)
NOISY_SAMPLES = 10
MODELS = ("gp_it2pfl", "neural_network", "gp_regression")


def closed_loop(
    task: str,
    model,
    seeds: list[int],
    tracking: TrackerConfig | None = None,
    safety: SafetyConfig | None = None,
    context_samples: int = 1,
    ray: RayConfig | None = None,
) -> dict:
    """Summary of ``model`` (None: the reference) on ``seeds``, safety on, as it2pf-assist.

    Each seed is one task of :func:`~torch_it2pf.parallel.parallel_map` (``ray``; default
    serial), with its own environment, operator and tracker, so the numbers do not depend on
    where the seeds ran."""
    calibration = None
    if model is not None:
        predictor = StreamingPredictor(model)
        calibration = calibrate(predictor, training_inputs(predictor.metadata))
    jobs = [
        SeedJob(
            task,
            seed,
            model,
            None if model is None else safety or SafetyConfig(),
            calibration,
            tracking,
            context_samples,
        )
        for seed in seeds
    ]
    runs = parallel_map(run_seed, jobs, ray or RayConfig(off=True))
    return summarise([metrics for metrics, _ in runs])


def _fit(config_data: dict, out: Path):
    from torch_it2pf.training.config import TrainConfig
    from torch_it2pf.training.overrides import build_config, merge_configs
    from torch_it2pf.training.trainer import train

    data = merge_configs(
        config_data, {"output_dir": str(out), "overwrite": True, "plots": False, "progress": False}
    )
    return train(build_config(TrainConfig, data), log=lambda line: None).model


#: the label prefix of the rows that run under the config's frames and context; the config's own
#: model is the first of them (``_drivers`` lists it before the baselines and the tracker row)
FRAMED = "frame/context"


def _drivers(
    task: str,
    configs: Path,
    work: Path,
    dagger: Path | None,
    baselines: bool,
    skip: tuple[str, ...] = (),
) -> list[tuple[str, object, TrackerConfig | None, str]]:
    """``(label, model or None, tracker, config file)`` of every driver of ``task`` not in
    ``skip``.

    The config ``configs/<task>.train.json`` names its own model, which drives the ``leader
    only`` (its ``action`` inputs alone, without context, frames and clocks), ``frame/context``
    and tracker rows; with ``baselines`` the other models of :data:`MODELS` run from their own
    ``<task>.<model>.train.json`` where the task has one (a setting chosen for that model), else
    under the same settings, labelled by name."""
    from torch_it2pf.registry import load_model
    from torch_it2pf.training.overrides import load_config_file

    path = configs / f"{task}.train.json"
    config = load_config_file(path)
    own = config.get("model", {}).get("name", "gp_it2pfl")
    plain = {k: v for k, v in config.items() if k not in ("context", "frames", "clocks")}
    plain["input"] = [s for s in config["input"] if s.startswith("action[")]
    plain["model"] = _leader_only_model(config.get("model", {}), plain["input"])
    framed = _fit(config, work / "frame")
    out: list[tuple[str, object, TrackerConfig | None, str]] = []
    if "reference" not in skip:
        out.append(("reference", None, None, "-"))
    if "leader only" not in skip:
        leader_only = _fit(plain, work / "leader_only")
        out.append((f"leader only, {own}", leader_only, None, f"{path}, action inputs only"))
    out.append((f"{FRAMED}, {own}", framed, None, str(path)))
    if baselines:
        for name in (m for m in MODELS if m != own):
            own_path = configs / f"{task}.{name}.train.json"
            if own_path.is_file():
                model = _fit(load_config_file(own_path), work / name)
                used = str(own_path)
            else:
                model = _fit({**config, "model": {"name": name}}, work / name)
                used = f"{path} with model {name}"
            out.append((f"{FRAMED}, {name}", model, None, used))
    if "tracker" not in skip:
        out.append((f"{FRAMED}, {own}, tracker 2 mm / 20 ms", framed, NOISY, str(path)))
    final = None if dagger is None else dagger / task / "final" / "checkpoint"
    if final is not None and final.is_dir():
        out.append((f"{FRAMED} + aggregation, {own}", load_model(final), None, str(final.parent)))
    return out


def _markdown(result: dict) -> str:
    lines = [
        "# Task frames, context and aggregation: closed-loop results",
        "",
        f"Generated by `{result['command']}`. Seeds {result['seeds'][0]}.."
        f"{result['seeds'][-1]} (evaluation seeds: no setting was chosen on them), safety "
        "layer on. RMSE of the commanded follower target against the "
        "operator's own second limb. Success with its 95 % Wilson interval; p: the exact "
        "McNemar test against the config's row on the same seeds (a small p: the two differ "
        "by more than chance). Versions: "
        + ", ".join(f"{k} {v}" for k, v in result.get("versions", {}).items())
        + ".",
        "",
    ]
    for task, rows in result["tasks"].items():
        lines += [
            f"## {task}",
            "",
            "| driver | success (95 % CI) | p vs the config | RMSE x / y / z (mm) | held steps | "
            "trained from |",
            "|---|---|---|---|---|---|",
        ]
        config_row: dict = next((r for k, r in rows.items() if k.startswith(f"{FRAMED}, ")), {})
        for label, s in rows.items():
            rmse = " / ".join(f"{1e3 * s['rmse'][c]:.1f}" for c in "xyz" if c in s["rmse"])
            low, high = s["success_interval"]
            paired = "-"
            if config_row and s is not config_row:
                p = paired_success_p(s["success_per_episode"], config_row["success_per_episode"])
                paired = f"{p:.2f}"
            lines.append(
                f"| {label} | {s['successes']}/{s['episodes']} ({low:.2f}-{high:.2f}) | {paired} | "
                f"{rmse} | {100 * s['hold_fraction']:.1f}% | {s.get('config', '-')} |"
            )
        lines.append("")
    return "\n".join(lines)


def _leader_only_model(model: dict, inputs: list[str]) -> dict:
    """The config's model for the leader-only driver: GP-IT2PFL's antecedent weights by name
    kept for the columns the ``action[...]`` ``inputs`` still name, dropped for the context and
    clocks it loses (weights given as a list, one per input of the full config, are dropped)."""
    weights = model.get("antecedent_weights")
    if weights is None:
        return model
    kept = {name for spec in inputs for name in split_top_level(spec.split("[", 1)[1][:-1])}
    rest = {k: v for k, v in model.items() if k != "antecedent_weights"}
    if isinstance(weights, dict) and any(k in kept for k in weights):
        rest["antecedent_weights"] = {k: v for k, v in weights.items() if k in kept}
    return rest


#: Drivers ``--skip`` may leave out.
SKIPPABLE = ("reference", "leader only", "tracker")


@dataclass
class FramesStudyOptions:
    """Options of ``python -m torch_it2pf.assist.frames_study``.

    Attributes:
        tasks: the tasks to run (each with its trainers/assist/TASK.train.json).
        seed: first closed-loop seed (the evaluation seeds start at 2000).
        count: closed-loop seeds per driver (>= 1).
        configs: directory of the per-task train configs.
        dagger: directory of DAgger runs (TASK/final), also run as drivers.
        baselines: also run the other models under the same settings.
        skip: drivers not to run (reference, leader only, tracker), e.g. measured before.
        work_dir: where the fitted checkpoints go.
        out: path stem of the tables written.
        ray: where the closed-loop seeds run (a local Ray by default; --ray.off serially).
    """

    tasks: list[str] = field(default_factory=list)
    seed: int = 2000
    count: int = 20
    configs: str = "trainers/assist"
    dagger: str | None = None
    baselines: bool = False
    skip: list[str] = field(default_factory=list)
    work_dir: str = "outputs/frames_study"
    out: str = "trainers/assist/frames_results"
    ray: RayConfig = field(default_factory=RayConfig)

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ValueError("give --tasks TASK [TASK ...]")
        for task in self.tasks:
            check_choice("--tasks", task, TASKS)
        for driver in self.skip:
            check_choice("--skip", driver, SKIPPABLE)
        check_at_least("--count", self.count, 1)


def main(argv: list[str] | None = None) -> int:
    """``python -m torch_it2pf.assist.frames_study --tasks T ... [options]`` (module doc)."""
    from torch_it2pf.training.command_line import run_options_cli

    prog, about = "python -m torch_it2pf.assist.frames_study", __doc__.split("\n")[0]
    return run_options_cli(FramesStudyOptions, argv, prog, about, _study)


def _study(args: FramesStudyOptions, argv: list[str]) -> None:
    seeds = list(range(args.seed, args.seed + args.count))
    result = {
        "command": "python -m torch_it2pf.assist.frames_study " + " ".join(argv),
        "seeds": seeds,
        "versions": package_versions(),
        "tasks": {},
    }
    stem, work_dir = Path(args.out), Path(args.work_dir)
    dagger = None if args.dagger is None else Path(args.dagger)
    for task in args.tasks:
        rows = result["tasks"][task] = {}
        for label, model, tracking, used in _drivers(
            task, Path(args.configs), work_dir / task, dagger, args.baselines, tuple(args.skip)
        ):
            rows[label] = {
                **closed_loop(
                    task,
                    model,
                    seeds,
                    tracking,
                    context_samples=1 if tracking is None else NOISY_SAMPLES,
                    ray=args.ray,
                ),
                "config": used,
            }
            print(f"{task} {label}: {rows[label]['successes']}/{len(seeds)}", flush=True)
            stem.with_suffix(".json").write_text(json.dumps(result, indent=1, default=float))
            stem.with_suffix(".md").write_text(_markdown(result))
    print(f"wrote {stem.with_suffix('.md')}")


if __name__ == "__main__":
    raise SystemExit(main())
