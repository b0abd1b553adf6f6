"""Diagnosis plot: one seed, several drivers, the follower's commanded target against the
operator's own second limb, with the steps on which the follower touched the object shaded.

    python -m torch_it2pf.assist.traces --task ball --seed 1002 \\
        --checkpoints outputs/assist/ball/gp_it2pfl outputs/assist/ball/gp_regression \\
        --out docs/images/assist_ball_traces.png

Every driver runs with the safety layer, calibrated on its training inputs as in the experiment.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from torch_it2pf.assist.assistant import Assistant
from torch_it2pf.assist.data import training_inputs
from torch_it2pf.assist.monitor import calibrate
from torch_it2pf.assist.predictor import StreamingPredictor
from torch_it2pf.assist.runner import AssistEpisode, run_episode
from torch_it2pf.assist.safety import SafetyConfig
from torch_it2pf.registry import load_model
from torch_it2pf.sim import TASKS, make_env, make_operator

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


def main(argv: list[str] | None = None) -> int:
    """Run each checkpoint on one seed and plot the traces."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", required=True, choices=TASKS)
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--checkpoints", type=Path, nargs="+", required=True)
    parser.add_argument("--components", nargs="+", default=["y", "z"])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    episodes = {}
    for ckpt in args.checkpoints:
        if not ckpt.exists():
            parser.error(f"{ckpt} does not exist")
        predictor = StreamingPredictor(load_model(ckpt))
        calibration = calibrate(predictor, training_inputs(predictor.metadata))
        env = make_env(args.task, args.seed)
        assistant = Assistant.build(predictor, env, SafetyConfig(), calibration)
        episodes[ckpt.name] = run_episode(env, make_operator(env, args.seed), assistant)
    plot_traces(
        episodes,
        args.components,
        args.out,
        title=f"{args.task}, seed {args.seed}: follower command by driver",
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
