"""Diagnosis plot: one seed, several drivers, the follower's commanded target against the
operator's own second limb, with the steps on which the follower touched the object shaded.

    python -m torch_it2pf.assist.traces --task ball --seed 1002 \\
        --checkpoints outputs/assist/ball/gp_it2pfl outputs/assist/ball/gp_regression \\
        --out docs/images/assist_ball_traces.png

Every driver runs with the safety layer, calibrated on its training inputs as in the experiment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torch_it2pf._validation import check_choice
from torch_it2pf.assist.assistant import Assistant
from torch_it2pf.assist.data import training_inputs
from torch_it2pf.assist.monitor import calibrate
from torch_it2pf.assist.predictor import StreamingPredictor
from torch_it2pf.assist.runner import AssistEpisode, run_episode
from torch_it2pf.assist.safety import SafetyConfig
from torch_it2pf.registry import load_model
from torch_it2pf.sim import TASKS, make_env, make_operator
from torch_it2pf.training.command_line import run_options_cli

__all__ = ["main", "plot_traces"]


def plot_traces(
    episodes: dict[str, AssistEpisode], components: list[str], path: str | Path, title: str = ""
) -> Path:
    """One panel per follower component: every driver's command and the reference (black).

    Args:
        episodes: driver name -> its episode (same task and seed).
        components: follower target components to plot, e.g. ``["y", "z"]``.
        path: PNG to write.
        title: figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from torch_it2pf.training.plots import save_figure

    fig, axes = plt.subplots(
        len(components), 1, figsize=(9, 2.4 * len(components)), sharex=True, squeeze=False
    )
    for ax, comp in zip(axes[:, 0], components, strict=True):
        for k, (name, ep) in enumerate(episodes.items()):
            i = ep.follower_names.index(comp)
            t = (np.arange(len(ep)) + 1) * ep.dt
            if k == 0:
                ax.plot(t, ep.follower_reference[:, i], "k", lw=2, label="operator's 2nd limb")
            outcome = "success" if ep.success[-1] else "failure"
            (line,) = ax.plot(t, ep.follower_command[:, i], lw=1, label=f"{name} ({outcome})")
            held = ep.contact[:, 1] & (ep.object_pos[:, 2] > ep.object_z0 + 0.02)
            ax.fill_between(
                t,
                0,
                1,
                where=held,
                color=line.get_color(),
                alpha=0.12,
                transform=ax.get_xaxis_transform(),
                lw=0,
            )
        ax.set_ylabel(f"follower {comp} (m)")
    axes[-1, 0].set_xlabel("time (s); shaded: the follower touches the lifted object")
    axes[0, 0].legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path, dpi=90)


@dataclass
class TracesOptions:
    """Options of ``python -m torch_it2pf.assist.traces``.

    Attributes:
        task: the simulated task.
        seed: the seed of the one episode each checkpoint drives.
        checkpoints: model directories to compare.
        components: follower target components to plot.
        out: the figure to write.
    """

    task: str = ""
    seed: int = 0
    checkpoints: list[str] = field(default_factory=list)
    components: list[str] = field(default_factory=lambda: ["y", "z"])
    out: str = ""

    def __post_init__(self) -> None:
        check_choice("--task", self.task, TASKS)
        if not self.checkpoints or not self.out:
            raise ValueError("give --checkpoints DIR [DIR ...] and --out FIGURE")
        for checkpoint in self.checkpoints:
            if not Path(checkpoint).exists():
                raise ValueError(f"{checkpoint} does not exist")


def main(argv: list[str] | None = None) -> int:
    """Run each checkpoint on one seed and plot the traces."""
    prog, about = "python -m torch_it2pf.assist.traces", __doc__.split("\n")[0]
    return run_options_cli(TracesOptions, argv, prog, about, _traces)


def driver_labels(checkpoints: list[str]) -> list[str]:
    """One distinct label per checkpoint path: its last path parts, as few as tell them apart
    (``A/checkpoint`` and ``B/checkpoint`` become those two, not ``checkpoint`` twice)."""
    parts = [Path(c).resolve().parts for c in checkpoints]
    for k in range(1, max(map(len, parts)) + 1):
        labels = ["/".join(p[-k:]) for p in parts]
        if len(set(labels)) == len(labels):
            return labels
    raise ValueError(f"--checkpoints names the same directory twice: {checkpoints}")


def _traces(args: TracesOptions, argv: list[str]) -> None:
    episodes = {}
    labels = driver_labels(args.checkpoints)
    for label, checkpoint in zip(labels, args.checkpoints, strict=True):
        predictor = StreamingPredictor(load_model(checkpoint))
        calibration = calibrate(predictor, training_inputs(predictor.metadata))
        env = make_env(args.task, args.seed)
        assistant = Assistant.build(predictor, env, SafetyConfig(), calibration)
        episodes[label] = run_episode(env, make_operator(env, args.seed), assistant)
    plot_traces(
        episodes,
        args.components,
        args.out,
        title=f"{args.task}, seed {args.seed}: follower command by driver",
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    raise SystemExit(main())
