"""Per-episode kinematic features of the z-scored inputs (paper eq 7 and 11)."""

from __future__ import annotations

import functools
from typing import NamedTuple

import torch
from torch import Tensor

from torch_it2pf.filtering import DerivativeFilter, estimate_derivatives

__all__ = ["Kinematics", "episode_bounds", "kinematics"]


class Kinematics(NamedTuple):
    """Filtered position, velocity and acceleration of the z-scores, each ``(N, n)``."""

    position: Tensor
    velocity: Tensor
    acceleration: Tensor


def episode_bounds(episode_index: Tensor) -> list[int]:
    """``[0, s_1, ..., N]``: the sample index where each episode starts, then ``N``."""
    starts = torch.nonzero(episode_index[1:] != episode_index[:-1]).flatten() + 1
    return [0, *starts.tolist(), int(episode_index.shape[0])]


@functools.lru_cache(maxsize=8)
def _scripted_filter(
    dt: float, process_noise: float, measurement_noise: float, gate: float, dtype: torch.dtype
) -> torch.jit.ScriptModule:
    module = DerivativeFilter(
        dt, process_noise=process_noise, measurement_noise=measurement_noise, gate=gate, dtype=dtype
    )
    return torch.jit.script(module)


def kinematics(
    z: Tensor,
    dt: float,
    episode_index: Tensor,
    *,
    causal: bool,
    process_noise: float,
    measurement_noise: float,
    gate: float = float("inf"),
) -> Kinematics:
    """Derivatives of ``z (N, n)`` by the constant-acceleration filter, restarted per episode.

    Causal mode gives the forward filter's states, what a streaming predictor sees. The model is
    linear, so the UKF equals the Kalman filter (tested); this mode runs the closed-form filter
    of :class:`~torch_it2pf.filtering.DerivativeFilter` in a scripted loop over all episodes at
    once (:func:`_filter_episodes`). Offline mode runs the UKF with the RTS smoother and the paper's
    forward-difference acceleration (:func:`~torch_it2pf.filtering.estimate_derivatives`).
    ``gate`` is the causal filter's innovation gate (:class:`DerivativeFilter`).
    """
    bounds = episode_bounds(episode_index)
    if not causal:
        position, velocity, acceleration = estimate_derivatives(
            z,
            dt,
            causal=False,
            process_noise=process_noise,
            measurement_noise=measurement_noise,
            episode_starts=bounds[1:-1],
        )
        return Kinematics(position, velocity, acceleration)
    filt = _scripted_filter(
        float(dt), float(process_noise), float(measurement_noise), float(gate), z.dtype
    )
    return Kinematics(*_filter_episodes(filt, z, bounds))


def _filter_episodes(
    filt: torch.jit.ScriptModule, z: Tensor, bounds: list[int]
) -> tuple[Tensor, Tensor, Tensor]:
    """The causal filter over every episode: ``(N, n)`` position, velocity, acceleration.

    Episodes of similar length are stacked into one ``(E, T_max, n)`` batch, each padded after
    its end with its last sample, so the filter's loop runs ``T_max`` steps for the whole group
    instead of once per sample (the rows are filtered independently, and the padding comes after
    the samples it could affect; the same numbers bit for bit); the padded rows are dropped. A
    group grows while its padded size stays within twice its samples.
    """
    lengths = [stop - start for start, stop in zip(bounds[:-1], bounds[1:], strict=True)]
    order = sorted(range(len(lengths)), key=lambda e: -lengths[e])
    groups: list[list[int]] = []
    samples = 0  # in the last group
    for episode in order:
        samples += lengths[episode]
        if groups and lengths[groups[-1][0]] * (len(groups[-1]) + 1) <= 2 * samples:
            groups[-1].append(episode)
        else:
            groups.append([episode])
            samples = lengths[episode]
    parts: dict[int, tuple[Tensor, ...]] = {}
    for group in groups:
        longest = lengths[group[0]]
        batch = z.new_empty(len(group), longest, z.shape[1])
        for row, episode in enumerate(group):
            start, length = bounds[episode], lengths[episode]
            batch[row, :length] = z[start : start + length]
            batch[row, length:] = z[start + length - 1]
        filtered = filt.filter(batch)
        for row, episode in enumerate(group):
            parts[episode] = tuple(part[row, : lengths[episode]] for part in filtered)
    position, velocity, acceleration = (
        torch.cat([parts[episode][k] for episode in range(len(lengths))]) for k in range(3)
    )
    return position, velocity, acceleration
