"""Scores of closed-loop episodes: success, completion time, RMSE to the reference, interventions.

* **success**: the task holds at the episode's last frame (as :class:`torch_it2pf.sim.Episode`);
* **completion time**: when the final unbroken run of success frames began (s after the start;
  success is the state *after* a step, so step ``t`` ends at ``(t + 1) dt``);
* **RMSE** per follower component, commanded target against what the operator's second limb
  would have commanded at the same step (:func:`torch_it2pf.metrics.rmse_per_axis`), over the
  components the model predicts; ``position_rmse`` is the mean of the x, y, z values (Table I's
  "average of the x, y and z-axis");
* **interventions**: steps on which each safety kind changed the command, and the share of steps
  held;
* **success interval**: the Wilson score interval of the success rate, and, for two drivers run on
  the same seeds, the exact McNemar test (:func:`paired_success_p`), so that 19/20 against 20/20
  reads as what it is;
* **follower_lift** (a diagnosis of failures): whether the follower ever touched the object while
  it was more than ``LIFT`` = 2 cm above its start height (hand-foot: the squeeze lifted it;
  peg transfer: the assistant took the ring in the air); **object_end**: where the object ended.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from torch_it2pf.assist.runner import AssistEpisode
from torch_it2pf.assist.safety import INTERVENTIONS
from torch_it2pf.metrics import rmse_per_axis

__all__ = [
    "LIFT",
    "Z_95",
    "EpisodeMetrics",
    "completion_time",
    "paired_success_p",
    "success_interval",
    "summarise",
]

LIFT = 0.02

#: the standard normal quantile of a two-sided 95 % interval
Z_95 = 1.959963984540054

_HOLDS = tuple(k for k in INTERVENTIONS if k.endswith("_hold"))


def completion_time(success: np.ndarray, dt: float) -> float:
    """Start (s) of the final run of True in ``success (T,)``; NaN if the last frame is False."""
    success = np.asarray(success, dtype=bool)
    if success.ndim != 1:
        raise ValueError(f"success must be 1-D, got shape {success.shape}")
    if success.size == 0 or not success[-1]:
        return math.nan
    failures = np.flatnonzero(~success)
    first = 0 if failures.size == 0 else int(failures[-1]) + 1
    return (first + 1) * dt


@dataclass(frozen=True)
class EpisodeMetrics:
    """Scores of one episode (see the module docstring).

    Attributes:
        success: task accomplished at the end.
        completion_time: s; NaN when not accomplished.
        duration: episode length (s).
        rmse: component name -> RMSE of the commanded follower target (m or rad).
        position_rmse: mean of the x, y, z RMSEs (m).
        interventions: safety kind -> steps it acted on.
        hold_fraction: share of steps on which a hold kind acted.
        follower_lift: the follower touched the object while it was lifted by > ``LIFT``.
        object_end: the object's final position ``[x, y, z]`` (m).
    """

    success: bool
    completion_time: float
    duration: float
    rmse: dict[str, float]
    position_rmse: float
    interventions: dict[str, int]
    hold_fraction: float
    follower_lift: bool
    object_end: list[float]

    @classmethod
    def of(cls, episode: AssistEpisode) -> EpisodeMetrics:
        """Score an :class:`~torch_it2pf.assist.runner.AssistEpisode`."""
        if len(episode) == 0:
            raise ValueError("cannot score an empty episode")
        idx = list(episode.predicted_index)
        per_axis = rmse_per_axis(
            episode.follower_reference[:, idx], episode.follower_command[:, idx]
        ).tolist()
        rmse = {episode.follower_names[i]: float(v) for i, v in zip(idx, per_axis, strict=True)}
        counts = episode.interventions.sum(axis=0)
        holds = episode.interventions[:, [INTERVENTIONS.index(k) for k in _HOLDS]].any(axis=1)
        position = [rmse[c] for c in ("x", "y", "z") if c in rmse]
        return cls(
            success=bool(episode.success[-1]),
            completion_time=completion_time(episode.success, episode.dt),
            duration=len(episode) * episode.dt,
            rmse=rmse,
            position_rmse=float(np.mean(position)) if position else math.nan,
            interventions={k: int(c) for k, c in zip(INTERVENTIONS, counts, strict=True)},
            hold_fraction=float(holds.mean()),
            follower_lift=bool(
                np.any(
                    episode.contact[:, 1] & (episode.object_pos[:, 2] > episode.object_z0 + LIFT)
                )
            ),
            object_end=episode.object_pos[-1].tolist(),
        )


def success_interval(successes: int, episodes: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a success rate (95 % with the default ``z``): the
    rates ``p`` with ``|k - n p| <= z sqrt(n p (1 - p))`` for ``k`` successes of ``n``. Unlike
    the normal approximation it stays in [0, 1] and is not a point at 0/n or n/n."""
    if episodes < 1 or not 0 <= successes <= episodes:
        raise ValueError(f"need 0 <= successes <= episodes >= 1, got {successes}/{episodes}")
    n, rate, z2 = episodes, successes / episodes, z * z
    centre = (rate + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(rate * (1 - rate) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def paired_success_p(a: Sequence[bool], b: Sequence[bool]) -> float:
    """Two-sided exact McNemar p-value of two drivers' successes on the same seeds (``a[i]``,
    ``b[i]``: seed ``i``): if both succeed equally often, the chance that the seeds only one of
    them solves split at least as unevenly as they did (binomial with p = 1/2). 1 when no seed
    is solved by one driver only."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes need the same seeds, got {len(a)} and {len(b)}")
    only_a = sum(bool(x) and not bool(y) for x, y in zip(a, b, strict=True))
    only_b = sum(bool(y) and not bool(x) for x, y in zip(a, b, strict=True))
    n = only_a + only_b
    tail = sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1)) / 2**n
    return min(1.0, 2.0 * tail)


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray([v for v in values if not math.isnan(v)], dtype=np.float64)
    if arr.size == 0:
        return math.nan, math.nan
    return float(arr.mean()), float(arr.std(ddof=1)) if arr.size > 1 else 0.0


def summarise(metrics: Sequence[EpisodeMetrics]) -> dict:
    """Aggregate over episodes: success rate with its 95 % interval and per-episode outcomes,
    completion time (successful episodes, mean and standard deviation), per-component and
    position RMSE (mean over episodes), interventions (mean steps per episode) and the mean hold
    fraction. JSON-serialisable."""
    if not metrics:
        raise ValueError("summarise needs at least one episode")
    time_mean, time_std = _mean_std([m.completion_time for m in metrics])
    names = list(metrics[0].rmse)
    successes = sum(bool(m.success) for m in metrics)
    return {
        "episodes": len(metrics),
        "successes": successes,
        "success_rate": successes / len(metrics),
        "success_interval": list(success_interval(successes, len(metrics))),
        "success_per_episode": [bool(m.success) for m in metrics],
        "completion_time_mean": time_mean,
        "completion_time_std": time_std,
        "duration_mean": float(np.mean([m.duration for m in metrics])),
        "rmse": {c: float(np.mean([m.rmse[c] for m in metrics])) for c in names},
        "position_rmse": float(np.mean([m.position_rmse for m in metrics])),
        "interventions": {
            k: float(np.mean([m.interventions[k] for m in metrics])) for k in INTERVENTIONS
        },
        "hold_fraction": float(np.mean([m.hold_fraction for m in metrics])),
        "follower_lift_rate": float(np.mean([m.follower_lift for m in metrics])),
    }
