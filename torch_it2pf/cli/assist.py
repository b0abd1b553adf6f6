"""``it2pf-assist``: a trained model drives the second limb in MuJoCo while the scripted operator
drives the leader; prints success, completion time, RMSE and safety interventions.

Example::

    it2pf-assist --task ball --checkpoint outputs/assist/ball/gp_it2pfl --episodes 5 --seed 1000

Episode ``i`` runs a fresh environment and operator both seeded ``--seed + i``; pick seeds that
did not record the training data (the shipped datasets were recorded with seed 0). The model
(eager from ``--checkpoint``, or the TorchScript file of ``--exported``) streams at 100 Hz on the
leader signal its metadata names; the safety layer (on unless ``--no-safety``) is calibrated on
the training inputs of the dataset recorded in that metadata. ``--reference`` runs the operator's
own second limb instead, for comparison. Object and goal poses the checkpoint reads (context
features, a frame origin, live poses) come from a tracker with ``--tracker-noise`` (mm),
``--tracker-latency`` (ms) and ``--tracker-dropout`` (probability per step); a missing reading
holds the follower, it never aborts the episode.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from torch_it2pf.cli._errors import fail
from torch_it2pf.sim.env import TASKS

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(prog="it2pf-assist", description=__doc__.split("\n")[0])
    p.add_argument("--task", required=True, choices=TASKS)
    p.add_argument("--checkpoint", type=Path, help="model directory written by a model's save")
    p.add_argument(
        "--exported",
        type=Path,
        help="TorchScript file from it2pf-export (used instead of the eager checkpoint)",
    )
    p.add_argument(
        "--reference",
        action="store_true",
        help="drive the follower by the operator's own second limb (no model)",
    )
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=1000, help="seed of episode 0 (default 1000)")
    p.add_argument("--no-safety", action="store_true", help="command the raw prediction")
    p.add_argument("--safety-config", type=Path, help="JSON of SafetyConfig fields")
    p.add_argument("--max-steps", type=int, default=None, help="cap on steps per episode")
    p.add_argument("--frames", type=Path, help="write a frame strip PNG per episode here")
    p.add_argument("--json", type=Path, help="write the summary and per-episode metrics here")
    p.add_argument(
        "--tracker-noise",
        type=float,
        default=0.0,
        help="tracker position noise std per axis (mm, default 0)",
    )
    p.add_argument(
        "--tracker-latency", type=float, default=0.0, help="tracker latency (ms, default 0)"
    )
    p.add_argument(
        "--tracker-dropout",
        type=float,
        default=0.0,
        help="probability that a tracker reading is missing (default 0)",
    )
    p.add_argument(
        "--context-samples",
        type=int,
        default=1,
        help="tracker readings averaged into each context value (default 1)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1: fastest for a batch-1 stream)",
    )
    return p


def _check(args: argparse.Namespace) -> None:
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.context_samples < 1:
        raise ValueError(f"--context-samples must be >= 1, got {args.context_samples}")
    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if not args.reference and args.checkpoint is None and args.exported is None:
        raise ValueError("give --checkpoint or --exported (or --reference)")
    for path in (args.checkpoint, args.exported, args.safety_config):
        if path is not None and not path.exists():
            raise ValueError(f"{path} does not exist")


def _assistant_factory(args: argparse.Namespace):
    """``(describe, build(env) -> Assistant | None)`` from the arguments."""
    if args.reference:
        return "reference (scripted second limb)", lambda env, seed: None
    import torch

    from torch_it2pf.assist import Assistant, SafetyConfig, StreamingPredictor, calibrate
    from torch_it2pf.assist.data import training_inputs
    from torch_it2pf.registry import load_model

    model = (
        torch.jit.load(str(args.exported))
        if args.exported is not None
        else load_model(args.checkpoint)
    )
    predictor = StreamingPredictor(model)
    config = None
    calibration = None
    if not args.no_safety:
        fields = json.loads(args.safety_config.read_text()) if args.safety_config else {}
        valid = [f.name for f in dataclasses.fields(SafetyConfig)]
        if not isinstance(fields, dict) or set(fields) - set(valid):
            raise ValueError(
                f"--safety-config {args.safety_config} must be a JSON object of "
                f"SafetyConfig fields ({', '.join(valid)}), got {fields!r}"
            )
        config = SafetyConfig(**fields)
        calibration = calibrate(predictor, training_inputs(predictor.metadata))
    name = predictor.metadata.get("model_name", type(model).__name__)
    from torch_it2pf.sim import PoseTracker, TrackerConfig

    tracking = TrackerConfig(
        args.tracker_noise * 1e-3, args.tracker_latency * 1e-3, args.tracker_dropout
    )
    describe = (
        f"{name}, {'TorchScript' if predictor.exported else 'eager'}, safety "
        f"{'off' if config is None else 'on'}"
    )
    metadata = predictor.metadata
    if metadata.get("frames") or metadata.get("context"):
        describe += (
            f", context {sorted(metadata.get('context', {}))}, frames "
            f"{sorted(metadata.get('frames', {}))}"
        )
    if any(str(s).startswith("observation.object_pose") for s in metadata.get("input_spec", [])):
        print(
            "warning: the model reads the object's live pose; in the loop the leader moves the "
            "object before the follower arrives, and a model that follows it may never grasp "
            "(README: causal confusion). Prefer a context feature or a task frame.",
            file=sys.stderr,
        )
    return describe, lambda env, seed: Assistant.build(
        predictor, env, config, calibration, PoseTracker(tracking, seed), args.context_samples
    )


def _summary_line(summary: dict) -> str:
    rmse = summary["rmse"]
    parts = [f"success {summary['successes']}/{summary['episodes']}"]
    if summary["successes"]:
        parts.append(
            f"completion {summary['completion_time_mean']:.2f} +- "
            f"{summary['completion_time_std']:.2f} s"
        )
    pos = [c for c in ("x", "y", "z") if c in rmse]
    parts.append(
        "RMSE " + "/".join(pos) + " " + "/".join(f"{1e3 * rmse[c]:.1f}" for c in pos) + " mm"
    )
    if "theta" in rmse:
        parts.append(f"theta {np.degrees(rmse['theta']):.2f} deg")
    per_ep = ", ".join(f"{k} {v:.1f}" for k, v in summary["interventions"].items() if v)
    parts.append(f"interventions/episode: {per_ep or 'none'}")
    parts.append(f"held {100 * summary['hold_fraction']:.1f}% of steps")
    return ", ".join(parts)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``it2pf-assist``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _check(args)
        import torch

        torch.set_num_threads(args.threads)
        describe, build = _assistant_factory(args)
    except (ValueError, OSError, RuntimeError) as err:
        fail(err)
    from torch_it2pf.assist import EpisodeMetrics, FrameRecorder, run_episode, summarise
    from torch_it2pf.sim import make_env, make_operator

    metrics = []
    for i in range(args.episodes):
        seed = args.seed + i
        env = make_env(args.task, seed)
        recorder = FrameRecorder() if args.frames is not None else None
        try:
            episode = run_episode(
                env,
                make_operator(env, seed),
                build(env, seed),
                max_steps=args.max_steps,
                on_step=recorder,
            )
        except ValueError as err:
            fail(err)
        m = EpisodeMetrics.of(episode)
        metrics.append(m)
        print(
            f"seed {seed}: {'success' if m.success else 'failure'} after "
            f"{m.duration:.2f} s, position RMSE {1e3 * m.position_rmse:.1f} mm, "
            f"interventions {sum(m.interventions.values())}",
            flush=True,
        )
        if recorder is not None:
            recorder.save_strip(
                args.frames / f"assist_{args.task}_seed{seed}.png",
                title=f"{args.task} seed {seed}: {describe}",
            )
        env.close()
    summary = summarise(metrics)
    print(f"it2pf-assist {args.task} ({describe}): {_summary_line(summary)}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "task": args.task,
                    "driver": describe,
                    "command": "it2pf-assist " + " ".join(sys.argv[1:] if argv is None else argv),
                    "summary": summary,
                    "episodes": [dataclasses.asdict(m) for m in metrics],
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
