"""``it2pf-assist``: a trained model drives the second limb in MuJoCo while the scripted operator
drives the leader; prints success, completion time, RMSE and safety interventions.

Example::

    it2pf-assist --task ball --checkpoint outputs/assist/ball/gp_it2pfl --episodes 5 --seed 1000

Episode ``i`` runs a fresh environment and operator both seeded ``--seed + i``; pick seeds that
did not record the training data (the shipped datasets were recorded with seed 0). The model
(eager from ``--checkpoint``, or the file of ``--exported`` in any format it2pf-export writes)
streams at 100 Hz on the leader signal its metadata names; the safety layer (on unless
``--no-safety``) is calibrated on the training inputs of the dataset recorded in that metadata.
``--reference`` runs the operator's own second limb instead, for comparison. Object and goal
poses the checkpoint reads (context features, a frame origin, live poses) come from a tracker
with ``--tracker-noise`` (mm), ``--tracker-latency`` (ms) and ``--tracker-dropout`` (probability
per step); a missing reading holds the follower, it never aborts the episode.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torch_it2pf._validation import check_at_least, check_choice
from torch_it2pf.cli._errors import fail
from torch_it2pf.sim.env import TASKS
from torch_it2pf.training.command_line import parse_args

__all__ = ["AssistConfig", "main"]


@dataclass
class AssistConfig:
    """Options of ``it2pf-assist``.

    Attributes:
        task: one of the simulated tasks (ball, block, conveyor, peg_transfer).
        checkpoint: model directory written by a model's save.
        exported: file from it2pf-export (TorchScript, or a GP-IT2PFL step as a batch-1
            program or AOTInductor package), used instead of the eager checkpoint.
        reference: drive the follower by the operator's own second limb (no model).
        episodes: episodes to run (>= 1); episode i is seeded seed + i.
        seed: seed of episode 0.
        safety: run the safety layer (--no-safety commands the raw prediction).
        safety_config: JSON file of SafetyConfig fields.
        max_steps: cap on steps per episode.
        frames: directory to write a frame strip PNG per episode to.
        json: file to write the summary and per-episode metrics to.
        tracker_noise: tracker position noise std per axis (mm).
        tracker_latency: tracker latency (ms).
        tracker_dropout: probability that a tracker reading is missing.
        context_samples: tracker readings averaged into each context value (>= 1).
        threads: torch CPU threads (1: fastest for a batch-1 stream).
    """

    task: str = ""
    checkpoint: str | None = None
    exported: str | None = None
    reference: bool = False
    episodes: int = 5
    seed: int = 1000
    safety: bool = True
    safety_config: str | None = None
    max_steps: int | None = None
    frames: str | None = None
    json: str | None = None
    tracker_noise: float = 0.0
    tracker_latency: float = 0.0
    tracker_dropout: float = 0.0
    context_samples: int = 1
    threads: int = 1

    def __post_init__(self) -> None:
        check_choice("--task", self.task, TASKS)
        check_at_least("--episodes", self.episodes, 1)
        check_at_least("--context-samples", self.context_samples, 1)
        check_at_least("--threads", self.threads, 1)
        check_at_least("--max-steps", self.max_steps, 1)
        if not 0.0 <= self.tracker_dropout <= 1.0:
            raise ValueError(f"--tracker-dropout must be in [0, 1], got {self.tracker_dropout}")
        if not self.reference and self.checkpoint is None and self.exported is None:
            raise ValueError("give --checkpoint or --exported (or --reference)")
        for path in (self.checkpoint, self.exported, self.safety_config):
            if path is not None and not Path(path).exists():
                raise ValueError(f"{path} does not exist")


def _assistant_factory(args: AssistConfig):
    """``(describe, build(env) -> Assistant | None)`` from the arguments."""
    if args.reference:
        return "reference (scripted second limb)", lambda env, seed: None

    from torch_it2pf.assist import Assistant, SafetyConfig, StreamingPredictor, calibrate
    from torch_it2pf.assist.data import training_inputs
    from torch_it2pf.export.exported_program import load_exported
    from torch_it2pf.registry import load_model

    if args.exported is not None:
        predictor = StreamingPredictor(load_exported(args.exported))
    else:
        assert args.checkpoint is not None  # AssistConfig checks one of them is given
        predictor = StreamingPredictor(load_model(args.checkpoint))
    config = None
    calibration = None
    if args.safety:
        fields = json.loads(Path(args.safety_config).read_text()) if args.safety_config else {}
        valid = [f.name for f in dataclasses.fields(SafetyConfig)]
        if not isinstance(fields, dict) or set(fields) - set(valid):
            raise ValueError(
                f"--safety-config {args.safety_config} must be a JSON object of "
                f"SafetyConfig fields ({', '.join(valid)}), got {fields!r}"
            )
        config = SafetyConfig(**fields)
        calibration = calibrate(predictor, training_inputs(predictor.metadata))
    name = predictor.metadata.get("model_name", type(predictor.model).__name__)
    from torch_it2pf.sim import PoseTracker, TrackerConfig

    tracking = TrackerConfig(
        args.tracker_noise * 1e-3, args.tracker_latency * 1e-3, args.tracker_dropout
    )
    describe = f"{name}, {predictor.kind}, safety {'off' if config is None else 'on'}"
    metadata = predictor.metadata
    if metadata.get("frames") or metadata.get("context"):
        describe += (
            f", context {sorted(metadata.get('context', {}))}, frames "
            f"{sorted(metadata.get('frames', {}))}"
        )
    if metadata.get("clocks"):
        describe += f", clocks {sorted(metadata['clocks'])}"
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
    low, high = summary["success_interval"]
    parts = [f"success {summary['successes']}/{summary['episodes']} (95% CI {low:.2f}-{high:.2f})"]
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
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parse_args(AssistConfig, argv, "it2pf-assist", __doc__.split("\n")[0])
        import torch

        torch.set_num_threads(args.threads)
        describe, build = _assistant_factory(args)
    except (ValueError, OSError, RuntimeError) as err:
        fail(err)
    from torch_it2pf.assist import EpisodeMetrics, FrameRecorder, run_episode, summarise
    from torch_it2pf.sim import make_env, make_operator

    metrics = []
    frames = None if args.frames is None else Path(args.frames)
    for i in range(args.episodes):
        seed = args.seed + i
        env = make_env(args.task, seed)
        recorder = FrameRecorder() if frames is not None else None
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
        if recorder is not None and frames is not None:
            recorder.save_strip(
                frames / f"assist_{args.task}_seed{seed}.png",
                title=f"{args.task} seed {seed}: {describe}",
            )
        env.close()
    summary = summarise(metrics)
    print(f"it2pf-assist {args.task} ({describe}): {_summary_line(summary)}")
    if args.json is not None:
        report = Path(args.json)
        report.parent.mkdir(parents=True, exist_ok=True)
        report.write_text(
            json.dumps(
                {
                    "task": args.task,
                    "driver": describe,
                    "command": "it2pf-assist " + " ".join(argv),
                    "summary": summary,
                    "episodes": [dataclasses.asdict(m) for m in metrics],
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
