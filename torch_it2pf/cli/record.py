"""``it2pf-record``: record scripted (or interactive) teleoperation episodes as a LeRobot dataset.

Example::

    it2pf-record --task ball --episodes 5 --seed 0 --root datasets/hand_foot_ball \\
        --repo-id torch-it2pf/hand_foot_ball --evaluate 20 \\
        --render-image docs/images/hand_foot_ball.png

Episode ``i`` is the ``i``-th reset of an environment and an operator both seeded with ``--seed``,
so a command re-creates its data exactly. ``--evaluate N`` runs ``N`` episodes of the same seed
stream (the recorded ones first) and reports the operator's success rate, episode length and
tracking error in the summary and the dataset card. ``--interactive`` opens the MuJoCo viewer:
drag the orange handles (double-click, then Ctrl + right mouse; Ctrl + left mouse turns a tool's
roll), keypad 7/4 and 9/6 open/close the leader's and follower's jaws, keypad Enter or End ends
the episode.
"""

from __future__ import annotations

import shlex
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import torch

from torch_it2pf._validation import check_at_least, check_choice
from torch_it2pf.cli._errors import fail
from torch_it2pf.data.recording import (
    EpisodeStats,
    create_dataset,
    quiet_recording_notices,
    write_card,
)
from torch_it2pf.parallel import RayConfig, parallel_map
from torch_it2pf.sim.env import CONTROL_DT, TASKS, TeleopEnv, make_env
from torch_it2pf.sim.episode import Episode, record_episode, record_seeded_episode
from torch_it2pf.sim.operators.profiles import PROFILES
from torch_it2pf.training.command_line import parse_args

__all__ = ["RecordConfig", "main"]


@dataclass
class RecordConfig:
    """Options of ``it2pf-record``.

    Attributes:
        task: the simulated task (ball, block, conveyor or peg_transfer).
        episodes: episodes to write (>= 1).
        seed: seed of placements and operator.
        profile: scripted operator profile (nominal: the shipped datasets' operator).
        root: dataset directory (must not exist).
        repo_id: LeRobot repo id (default torch-it2pf/TASK).
        max_frames: cap on frames per episode.
        evaluate: report the operator's statistics over this many episodes (>= episodes; 0: no).
        interactive: drive the targets with the mouse in the MuJoCo viewer.
        render_image: write a PNG of the scene (start, grasp, end) here.
        save: write the dataset (--no-save runs without writing one).
        episode_seeds: episode i runs a fresh environment and operator seeded seed + i (as
            it2pf-assist does) instead of the i-th reset of one environment seeded seed (the
            shipped datasets' scheme); the episodes are then independent and run as Ray tasks.
        ray: where those tasks run (a local Ray by default; --ray.off serially).
        threads: torch CPU threads (1: fastest for this small-matrix work).
    """

    task: str = ""
    episodes: int = 5
    seed: int = 0
    profile: str = "nominal"
    root: str | None = None
    repo_id: str | None = None
    max_frames: int | None = None
    evaluate: int = 0
    interactive: bool = False
    render_image: str | None = None
    save: bool = True
    episode_seeds: bool = False
    ray: RayConfig = field(default_factory=RayConfig)
    threads: int = 1

    def __post_init__(self) -> None:
        check_choice("--task", self.task, TASKS)
        check_choice("--profile", self.profile, PROFILES)
        check_at_least("--episodes", self.episodes, 1)
        check_at_least("--threads", self.threads, 1)
        check_at_least("--max-frames", self.max_frames, 1)
        if self.evaluate and self.evaluate < self.episodes:
            raise ValueError(
                f"--evaluate ({self.evaluate}) must be >= --episodes ({self.episodes})"
            )
        if self.evaluate and self.interactive:
            raise ValueError("--evaluate runs the scripted operator; drop it with --interactive")
        if self.episode_seeds and self.interactive:
            raise ValueError(
                "--episode-seeds seeds the scripted operator; drop it with --interactive"
            )
        if self.profile != "nominal" and self.interactive:
            raise ValueError("--profile sets the scripted operator; drop it with --interactive")
        if self.save and self.root is None:
            raise ValueError("--root is required unless --no-save is given")
        if self.save and self.root is not None and Path(self.root).exists():
            raise ValueError(f"--root {self.root} already exists; choose a new directory")


def _episodes(args: RecordConfig, env: TeleopEnv) -> Iterator[Episode]:
    """The scripted episodes in order: the resets of ``env`` and one operator, or with
    ``--episode-seeds`` independent episodes run by :func:`parallel_map`."""
    from tqdm import tqdm

    from torch_it2pf.sim.operators import make_operator

    count = max(args.episodes, args.evaluate)
    if args.episode_seeds:
        one = partial(
            record_seeded_episode, args.task, profile=args.profile, max_frames=args.max_frames
        )
        yield from parallel_map(one, [args.seed + i for i in range(count)], args.ray)
        return
    operator = make_operator(env, args.seed, args.profile)
    for _ in tqdm(range(count), desc=f"it2pf-record {args.task}", unit="episode"):
        yield record_episode(env, operator, max_frames=args.max_frames)


def _scripted(args: RecordConfig, env: TeleopEnv, dataset) -> list[EpisodeStats]:
    from torch_it2pf.data.recording import episode_frames

    stats = []
    for i, episode in enumerate(_episodes(args, env)):
        stats.append(EpisodeStats.of(episode, recorded=i < args.episodes))
        if dataset is not None and i < args.episodes:
            for frame in episode_frames(episode):
                dataset.add_frame(frame)
            dataset.save_episode()
    return stats


def _interactive(args: RecordConfig, env: TeleopEnv, dataset) -> list[EpisodeStats]:
    import mujoco
    import mujoco.viewer

    from torch_it2pf.data.recording import TASK_TEXT, make_frame
    from torch_it2pf.sim.handles import JawKeys, handle_target

    keys, stats = JawKeys(), []
    with mujoco.viewer.launch_passive(env.model, env.data, key_callback=keys.on_key) as viewer:
        for _ in range(args.episodes):
            obs, keys.finished, errors, success = env.reset(), False, [], False
            while (
                viewer.is_running()
                and not keys.finished
                and (args.max_frames is None or len(errors) < args.max_frames)
            ):
                start = time.perf_counter()
                with viewer.lock():
                    # move a dragged handle (mocap body) to the mouse pose, then follow it
                    mujoco.mjv_applyPerturbPose(env.model, env.data, viewer.perturb, 0)
                    nxt = env.step(
                        handle_target(env, "leader", keys), handle_target(env, "follower", keys)
                    )
                    success = env.success()
                lt, ft = env.last_targets
                if dataset is not None:
                    dataset.add_frame(make_frame(obs, lt, ft, success, TASK_TEXT[args.task]))
                errors.append(
                    0.5
                    * (
                        np.linalg.norm(lt[:3] - nxt["leader_pose"][:3])
                        + np.linalg.norm(ft[:3] - nxt["follower_pose"][:3])
                    )
                )
                obs = nxt
                viewer.sync()
                time.sleep(max(0.0, CONTROL_DT - (time.perf_counter() - start)))
            if not errors:
                break
            if dataset is not None:
                dataset.save_episode()
            err = float(np.mean(errors))
            stats.append(EpisodeStats(len(errors), success, err, float("nan")))
    return stats


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``it2pf-record``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parse_args(RecordConfig, argv, "it2pf-record", __doc__.split("\n")[0])
    except ValueError as err:
        fail(err)
    torch.set_num_threads(args.threads)
    quiet_recording_notices()
    repo_id = args.repo_id or f"torch-it2pf/{args.task}"
    env = make_env(args.task, args.seed)
    root = Path(args.root) if args.root is not None else None  # RecordConfig: set when saving
    dataset = create_dataset(env, repo_id, root) if args.save and root is not None else None
    stats = (_interactive if args.interactive else _scripted)(args, env, dataset)
    if dataset is not None:
        dataset.finalize()
    if args.render_image is not None:
        from torch_it2pf.sim.operators import make_operator
        from torch_it2pf.sim.snapshot import episode_snapshots, save_png

        shots = make_env(args.task, args.seed)
        operator = make_operator(shots, args.seed, args.profile)
        save_png(episode_snapshots(shots, operator), args.render_image)
    rec = [s for s in stats if s.recorded]
    wins = sum(s.success for s in rec)
    print(
        f"it2pf-record {args.task}: {len(rec)} episodes, {sum(s.frames for s in rec)} frames, "
        f"success {wins}/{len(rec)} ({100.0 * wins / max(len(rec), 1):.0f}%), mean tracking "
        f"error {1e3 * np.mean([s.tracking_error for s in rec] or [np.nan]):.2f} mm"
        + ("" if dataset is None else f" -> {root}")
    )
    if len(stats) > len(rec):
        print(
            f"evaluation over {len(stats)} episodes: success "
            f"{sum(s.success for s in stats)}/{len(stats)}, mean length "
            f"{np.mean([s.frames for s in stats]):.0f} frames, mean tracking error "
            f"{1e3 * np.mean([s.tracking_error for s in stats]):.2f} mm"
        )
    if dataset is not None and root is not None:
        command = "it2pf-record " + shlex.join(argv)
        write_card(
            root,
            env,
            repo_id,
            args.seed,
            stats,
            command,
            args.render_image,
            how="interactive operator" if args.interactive else "scripted operator",
            profile=None if args.interactive else args.profile,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
