"""Write teleoperation episodes as LeRobot datasets (format v3.0, 100 fps, no video).

Features (float32 unless noted; every vector feature carries its component ``names``):

* ``observation.state`` ``(n_state,)`` rad / m: measured joints, ``leader_<joint>`` then
  ``follower_<joint>``;
* ``observation.leader_ee``, ``observation.follower_ee``: end-effector pose from
  pytorch-kinematics forward kinematics of the measured joints, ``x, y, z`` (m, world frame),
  plus ``roll, theta`` (rad) for the laparoscopic tools;
* ``observation.object_pose`` ``(7,)``: object ``x, y, z`` (m) and quaternion ``qw, qx, qy, qz``;
* ``observation.goal_pose`` ``(7,)``: the task's goal landmark (basin, first destination area,
  target area, target peg), same layout; constant within an episode (a context feature);
* ``action``: commanded targets, ``leader_<component>`` then ``follower_<component>``;
* ``next.success`` ``(1,)`` bool: task accomplished after the frame's action; the episode
  succeeded iff its last frame says so.

Frame ``t`` holds the observation before action ``t`` (LeRobot convention).
"""

from __future__ import annotations

import inspect
import logging
import os
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torch_it2pf.sim.env import CONTROL_DT, TeleopEnv, make_env
from torch_it2pf.sim.episode import Episode, record_episode
from torch_it2pf.sim.operators import PLANNERS, get_profile, make_operator

__all__ = [
    "FPS",
    "ROBOT_TYPES",
    "TASK_TEXT",
    "EpisodeStats",
    "create_dataset",
    "dataset_features",
    "episode_frames",
    "make_frame",
    "quiet_recording_notices",
    "record_columns",
    "write_card",
]

FPS = round(1.0 / CONTROL_DT)
TASK_TEXT = {
    "ball": "Squeeze the soft ball between the two plates, lift it off its pedestal and drop it "
    "into the basin.",
    "block": "Squeeze the block between the two plates, move it from the right red area to the "
    "left one and back.",
    "conveyor": "Catch the block riding the conveyor between the two plates and place it in the "
    "red target area.",
    "peg_transfer": "Main tool: lift the ring off its peg and hand it over; assistant tool: take "
    "it and put it on the red target peg.",
}
ROBOT_TYPES = {"arm": "dual_panda_plate", "tool": "dual_rcm_laparoscopic_tool"}
_OBJECT_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]


def dataset_features(env: TeleopEnv) -> dict[str, dict]:
    """LeRobot feature specification of ``env``'s recordings."""
    lead, follow = env.target_names["leader"], env.target_names["follower"]

    def vec(names: list[str], dtype: str = "float32") -> dict:
        return {"dtype": dtype, "shape": (len(names),), "names": names}

    return {
        "observation.state": vec(list(env.state_names)),
        "observation.leader_ee": vec(list(lead)),
        "observation.follower_ee": vec(list(follow)),
        "observation.object_pose": vec(_OBJECT_NAMES),
        "observation.goal_pose": vec(_OBJECT_NAMES),
        "action": vec([f"leader_{n}" for n in lead] + [f"follower_{n}" for n in follow]),
        "next.success": vec(["success"], "bool"),
    }


def make_frame(
    obs: dict[str, np.ndarray],
    leader_target: np.ndarray,
    follower_target: np.ndarray,
    success: bool,
    task: str,
) -> dict:
    """One ``add_frame`` dict from an observation, the action taken after it and the outcome.

    Args:
        obs: observation before the action (see :mod:`torch_it2pf.sim.env`).
        leader_target, follower_target: the commanded targets, shapes ``(d_l,)``, ``(d_f,)``.
        success: task accomplished after the action.
        task: the task text (``TASK_TEXT[name]``).

    Raises:
        ValueError: if an array is not finite.
    """
    frame = {
        "observation.state": obs["joint_pos"],
        "observation.leader_ee": obs["leader_pose"],
        "observation.follower_ee": obs["follower_pose"],
        "observation.object_pose": obs["object_pose"],
        "observation.goal_pose": obs["goal_pose"],
        "action": np.concatenate([np.ravel(leader_target), np.ravel(follower_target)]),
    }
    frame = {k: np.asarray(v, dtype=np.float32) for k, v in frame.items()}
    for key, value in frame.items():
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{key} contains NaN or inf")
    frame["next.success"] = np.array([bool(success)])
    frame["task"] = task
    return frame


def episode_frames(episode: Episode) -> Iterator[dict]:
    """The ``add_frame`` dicts of a recorded episode, in order."""
    text = TASK_TEXT[episode.task]
    for t in range(len(episode)):
        obs = {
            "joint_pos": episode.joint_pos[t],
            "leader_pose": episode.leader_pose[t],
            "follower_pose": episode.follower_pose[t],
            "object_pose": episode.object_pose[t],
            "goal_pose": episode.goal_pose[t],
        }
        yield make_frame(
            obs,
            episode.leader_target[t],
            episode.follower_target[t],
            bool(episode.success[t]),
            text,
        )


def record_columns(
    task: str,
    profile: str = "nominal",
    seed: int = 0,
    episodes: int = 1,
    max_frames: int | None = None,
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, dict], list[EpisodeStats]]:
    """Scripted episodes as the columns a dataset of them would hold, without writing one.

    The same frames as ``it2pf-record --task TASK --profile PROFILE --seed SEED --episodes N``
    (float32 as stored; ``next.success`` bool).

    Returns:
        ``{feature: (T, size)}`` columns, ``(T,)`` int64 episode index, the features (as
        :func:`dataset_features`), and each episode's :class:`EpisodeStats`.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    env = make_env(task, seed)
    operator = make_operator(env, seed, profile)
    rows: dict[str, list[np.ndarray]] = {}
    index, stats = [], []
    for i in range(episodes):
        episode = record_episode(env, operator, max_frames=max_frames)
        stats.append(EpisodeStats.of(episode))
        index.append(np.full(len(episode), i, dtype=np.int64))
        for frame in episode_frames(episode):
            for key, value in frame.items():
                if key != "task":
                    rows.setdefault(key, []).append(value)
    columns = {key: np.stack(values) for key, values in rows.items()}
    return columns, np.concatenate(index), dataset_features(env), stats


class _DropTorchcodecNotice(logging.Filter):
    """Drops LeRobot's notice that torchcodec cannot load: recording writes no video, and the
    notice is about 100 lines of FFmpeg loading tracebacks."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "torchcodec" not in record.getMessage()


def quiet_recording_notices() -> None:
    """Silences third-party notices that are not the user's business while datasets are written
    and read (``it2pf-record``, DAgger); other warnings stay.

    The "Map: 100%" bar of every saved episode belongs to ``datasets``. Turning it off in code
    does not last: LeRobot's loaders turn the bars back on when they finish reading, so a
    DAgger run, which reads a dataset between writes, printed them again. When ``datasets`` is
    not imported yet, the bars are turned off through ``HF_DATASETS_DISABLE_PROGRESS_BARS``
    instead, which ``datasets`` lets no code override (the user's own setting is kept).
    """
    if "datasets" not in sys.modules:
        os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")
        warnings.filterwarnings("ignore", message="Cannot enable progress bars")
    from datasets.utils import disable_progress_bars

    logging.getLogger("lerobot.utils.import_utils").addFilter(_DropTorchcodecNotice())
    disable_progress_bars()


def create_dataset(env: TeleopEnv, repo_id: str, root: str | Path):
    """An empty LeRobot dataset for ``env``'s features at ``root`` (must not exist yet)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    if root.exists():
        raise ValueError(f"dataset root {root} already exists; choose a new directory")
    return LeRobotDataset.create(
        repo_id=repo_id,
        fps=FPS,
        features=dataset_features(env),
        root=root,
        robot_type=ROBOT_TYPES[env.leader.spec.kind],
        use_videos=False,
    )


@dataclass(frozen=True)
class EpisodeStats:
    """Summary of one episode: frames, success, mean tracking error (m; overall, free space)."""

    frames: int
    success: bool
    tracking_error: float
    free_tracking_error: float
    recorded: bool = True

    @classmethod
    def of(cls, episode: Episode, recorded: bool = True) -> EpisodeStats:
        """Summary of a recorded :class:`~torch_it2pf.sim.episode.Episode`."""
        return cls(
            len(episode),
            episode.succeeded,
            episode.tracking_error(),
            episode.tracking_error(free_only=True),
            recorded,
        )


def _units(key: str, names: list[str]) -> str:
    if key == "observation.state":
        return "rad" if all("joint" in n for n in names) else "rad (hinges), m (insertion)"
    if key in ("observation.object_pose", "observation.goal_pose"):
        return "m, unit quaternion"
    if key == "next.success":
        return "bool"
    return "m" if not any(n.endswith(("roll", "theta")) for n in names) else "m (x, y, z), rad"


def _doc(obj) -> str:
    return " ".join(inspect.cleandoc(inspect.getdoc(obj) or "").split())


def write_card(
    root: str | Path,
    env: TeleopEnv,
    repo_id: str,
    seed: int,
    stats: list[EpisodeStats],
    command: str,
    image: str | Path | None = None,
    how: str = "scripted operator",
    profile: str | None = "nominal",
) -> Path:
    """Write the dataset card ``root/README.md``: provenance, features, statistics, command.

    Args:
        root: dataset root.
        env: the environment that was recorded (for feature names).
        repo_id: LeRobot repo id.
        seed: ``--seed`` of the recording.
        stats: per-episode statistics; the ``recorded`` ones are in the dataset, all of them
            form the operator evaluation.
        command: the exact command that re-creates the dataset.
        image: optional picture of the scene (linked relative to ``root``).
        how: who drove the limbs.
        profile: name of the scripted operator's profile (``None``: no scripted operator).
    """
    root = Path(root)
    rec = [s for s in stats if s.recorded]
    lines = [
        f"# {root.name}: {env.task_name} ({repo_id})",
        "",
        f"{TASK_TEXT[env.task_name]}",
        "",
        f"LeRobot dataset v3.0, {FPS} fps, {len(rec)} episodes, {sum(s.frames for s in rec)} "
        f"frames, recorded in MuJoCo by the torch-it2pf {how} (seed {seed}); leader = "
        f"{env.leader.spec.prefix.rstrip('_')} {env.leader.spec.kind}, follower = "
        f"{env.follower.spec.prefix.rstrip('_')} {env.follower.spec.kind}. Targets become "
        "joint commands by one damped-least-squares IK step per frame on the "
        "pytorch-kinematics chain; objects are held by contact (squeeze / jaws) only.",
        "",
    ]
    if image is not None:
        lines += [f"![scene: start, grasp, end]({os.path.relpath(image, root)})", ""]
    planner = PLANNERS[env.task_name]
    lines += [
        "## How it was recorded",
        "",
        f"- Scene and success: {_doc(inspect.getmodule(type(env.task)))}",
        f"- Task: {_doc(type(env.task))}",
        f"- Operator: {_doc(planner)} {_doc(inspect.getmodule(planner))}",
        f"- Control: {FPS} Hz, {env.n_substeps} physics steps of "
        f"{1e3 * env.model.opt.timestep:.0f} ms per frame; position actuators with "
        "gravity compensation.",
    ]
    if profile is not None:
        fields = ", ".join(f"{k} {v:g}" for k, v in vars(get_profile(profile)).items())
        lines.append(f"- Operator profile: {profile} ({fields}).")
    lines += [
        "",
        "Re-create it (deterministic):",
        "",
        "```",
        command,
        "```",
        "",
        "## Features",
        "",
        "| key | shape | names | units |",
        "|---|---|---|---|",
    ]
    for key, ft in dataset_features(env).items():
        lines.append(
            f"| `{key}` | {list(ft['shape'])} | {', '.join(ft['names'])} | "
            f"{_units(key, ft['names'])} |"
        )
    lines += [
        "",
        "Frame t holds the observation before action t; `next.success` is the task "
        "state after it (the episode succeeded iff its last frame says so).",
        "",
        "## Episodes",
        "",
        "| episode | frames | success | tracking error (mm) | free-space tracking error (mm) |",
        "|---|---|---|---|---|",
    ]
    for i, s in enumerate(rec):
        lines.append(
            f"| {i} | {s.frames} | {s.success} | {1e3 * s.tracking_error:.2f} | "
            f"{1e3 * s.free_tracking_error:.2f} |"
        )
    if len(stats) > len(rec):
        ok = sum(s.success for s in stats)
        lines += [
            "",
            f"## Operator evaluation ({len(stats)} episodes of the same seed stream)",
            "",
            "| task | successes | mean length (frames) | mean tracking error (mm) | "
            "free-space (mm) |",
            "|---|---|---|---|---|",
            f"| {env.task_name} | {ok}/{len(stats)} | "
            f"{np.mean([s.frames for s in stats]):.0f} | "
            f"{1e3 * np.mean([s.tracking_error for s in stats]):.2f} | "
            f"{1e3 * np.mean([s.free_tracking_error for s in stats]):.2f} |",
        ]
    lines += [
        "",
        "Tracking error: distance between the commanded position and the position "
        "reached at the end of its control period; squeezing commands the plates or jaws "
        "inside the object on purpose, the free-space column leaves out contact frames.",
        "",
        "## Load",
        "",
        "```python",
        "from lerobot.datasets.lerobot_dataset import LeRobotDataset",
        f"ds = LeRobotDataset({repo_id!r}, root={str(root)!r})",
        "```",
        "",
    ]
    path = root / "README.md"
    path.write_text("\n".join(lines))
    return path
