"""A synthetic two-limb coordination benchmark with a known ground truth.

A *leader* limb (the foot-driven right arm, inputs ``x``) performs a pick-and-place task in four
phases; a *follower* limb (the hand-driven left arm, outputs ``y``) coordinates with it, the two
squeezing the object between their contact plates (paper, section III). Positions are in metres in
a world frame with y pointing left; the optional 4th channel is a gripper/jaw angle in rad.

Leader, per episode (object size, placement within the start/pick/place areas, timing and
waypoints all randomised): 0 reach: from a start pose on the right to the object's right face;
1 grasp: squeeze it by a few mm and lift it off the table; 2 transport: carry it 10 cm to the left
and up to the place area over a lifting arc; 3 release: back off, out and up. Each phase is a
minimum-jerk movement (then a hold), so p and v are smooth.

Follower: a phase-dependent coordination law gives a target ``q*(p, v)`` from the leader's intended
position ``p`` and velocity ``v`` (``M`` mirrors across the object's midplane ``y = c``):
    reach     q* = M(p - tau_r v)                      mirrors the leader, lagging by tau_r;
    grasp     q* = M(p + tau_g v)                      mirrors the squeeze, leading by tau_g;
    transport q* = p + R_z(psi) w e_y - d |v|^2 e_z     rigid carry at plate separation w: the
              object yaws by psi = psi_max tanh(v_x / v0) when dragged along x, sags with speed;
    release   q* = M(p - tau_r v), c = the placed object's midplane.
The laws agree at the phase boundaries (where v = 0); the follower arm tracks q* through
critically damped second-order dynamics (natural frequency f_n ~ 3 Hz), so regime switches stay
smooth and the follower's response also depends on history. The jaw angles open on reach, close on
grasp, hold in transport (the follower tightens with speed) and reopen on release. The coupling
constants (tau_r, tau_g, psi_max, d, f_n) vary per episode like an operator's style, so held-out
episodes test generalisation. The law is a plausible coordination model, not the GP-IT2PFL model.

An :class:`OperatorProfile` shifts what a second person would do differently: the speed (the same
task in fewer samples), where in the areas the object is placed and how widely placements vary,
how long the holds (pauses) last, and how much tremor and noise the limbs carry. ``PROFILES``
holds the named ones the cross-operator recipe trains on one and tests on another.

Both limbs get physiological tremor (two sinusoids of 8-12 Hz per channel; RMS ``tremor_std``) and
Gaussian measurement noise (std ``noise_std``), more on the leader: a foot is noisier than a hand.
``x_clean``/``y_clean`` are the motions before measurement noise (tremor included).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

__all__ = ["CoupledLimbData", "OperatorProfile", "PROFILES", "make_coupled_limb_benchmark"]

_CHANNELS = ("x", "y", "z", "theta")
_V0 = 0.25  # m/s, speed scale of the speed-dependent couplings
# (centre, half-width) of the start, pick and place areas in m: fixed like the marked areas of the
# paper's tasks, the placement inside them varying per episode.
_AREAS = tuple(
    (np.array(c), np.array(h))
    for c, h in [
        ((0.33, -0.30, 0.29), (0.03, 0.03, 0.03)),
        ((0.51, 0.00, 0.10), (0.04, 0.02, 0.02)),
        ((0.44, 0.10, 0.14), (0.04, 0.02, 0.02)),
    ]
)


@dataclasses.dataclass(frozen=True)
class OperatorProfile:
    """How one operator performs the task (see the module docstring).

    Attributes:
        speed: movements take ``1 / speed`` of the nominal samples per episode.
        offset: ``(3,)`` shift of every area's centre in m (where this person works).
        spread: scale of the areas' half-widths (how widely placements vary).
        hold: scale of the share of each phase spent holding still (pauses, hesitation).
        tremor, noise: scales of the tremor RMS and measurement noise std of both limbs.
    """

    speed: float = 1.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spread: float = 1.0
    hold: float = 1.0
    tremor: float = 1.0
    noise: float = 1.0


#: Named operator profiles: a nominal one, a brisk one (fast, short pauses, more tremor) and a
#: wide one (works further forward and to the left, placements vary twice as much, hesitates).
PROFILES = {
    "nominal": OperatorProfile(),
    "brisk": OperatorProfile(speed=1.4, offset=(0.0, -0.02, 0.01), hold=0.5, tremor=2.0, noise=1.5),
    "wide": OperatorProfile(speed=0.85, offset=(0.04, 0.03, 0.0), spread=2.0, hold=2.0),
}


@dataclasses.dataclass(frozen=True)
class CoupledLimbData:
    """Benchmark samples; ``N`` = episodes x samples per episode, episodes contiguous.

    Attributes:
        x, x_clean: ``(N, n)`` measured and noise-free leader samples.
        y, y_clean: ``(N, p)`` measured and noise-free follower samples.
        episode_index: ``(N,)`` int64 episode ids.
        phase: ``(N,)`` int64 task phase (0 reach, 1 grasp, 2 transport, 3 release).
        time: ``(N,)`` time within the episode in s.
        dt: sample time in s.
        input_names, output_names: channel names.
    """

    x: Tensor
    y: Tensor
    x_clean: Tensor
    y_clean: Tensor
    episode_index: Tensor
    phase: Tensor
    time: Tensor
    dt: float
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    @property
    def episodes(self) -> list[int]:
        """The episode ids present, in order."""
        return torch.unique_consecutive(self.episode_index).tolist()

    def select(self, episodes: Sequence[int]) -> CoupledLimbData:
        """The samples of the given episodes (ids kept)."""
        unknown = sorted(set(episodes) - set(self.episodes))
        if unknown:
            raise ValueError(f"unknown episode ids {unknown}; present: {self.episodes}")
        rows = torch.isin(self.episode_index, torch.as_tensor(list(episodes), dtype=torch.int64))
        tensors = {
            f.name: getattr(self, f.name)[rows]
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), Tensor)
        }
        return dataclasses.replace(self, **tensors)

    def split(
        self, test_episodes: Sequence[int] | None = None
    ) -> tuple[CoupledLimbData, CoupledLimbData]:
        """``(train, test)`` by episode; by default the last ``max(1, round(0.2 E))`` are test."""
        ids = self.episodes
        test = (
            list(test_episodes)
            if test_episodes is not None
            else ids[-max(1, round(0.2 * len(ids))) :]
        )
        train = [e for e in ids if e not in test]
        if not train or not test:
            raise ValueError(f"split needs training and test episodes, got test={test} of {ids}")
        return self.select(train), self.select(test)


def _min_jerk(
    a: np.ndarray, b: np.ndarray, tau: np.ndarray, duration: float, bump: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk move ``a -> b`` at normalised times ``tau (T,)`` plus a ``16 s^2 (1-s)^2`` bump;
    returns position and velocity ``(T, len(a))``."""
    t = tau[:, None]
    s, ds = 10 * t**3 - 15 * t**4 + 6 * t**5, 30 * t**2 - 60 * t**3 + 30 * t**4
    pos, vel = a + (b - a) * s, (b - a) * ds / duration
    if bump is not None:
        pos = pos + bump * 16 * t**2 * (1 - t) ** 2
        vel = vel + bump * 32 * t * (1 - t) * (1 - 2 * t) / duration
    return pos, vel


def _leader(
    rng: np.random.Generator, n: int, dt: float, profile: OperatorProfile
) -> dict[str, np.ndarray]:
    """Leader motion of one episode of ``n`` samples: position/velocity ``p, v (n, 3)``, jaw angle
    and rate ``th, om (n, 1)``, ``phase (n,)``, and the task geometry the follower couples to."""
    width, squeeze = rng.uniform(0.12, 0.16), rng.uniform(0.005, 0.015)
    offset = np.asarray(profile.offset)
    start, obj, place = (
        rng.uniform(
            centre + offset - profile.spread * half, centre + offset + profile.spread * half
        )
        for centre, half in _AREAS
    )
    held = width - 2 * squeeze  # plate separation while holding
    grasped = obj + [0, squeeze - width / 2, rng.uniform(0.01, 0.03)]
    placed = place - [0, held / 2, 0]
    retreat = [rng.uniform(-0.02, 0.02), -rng.uniform(0.05, 0.08), rng.uniform(0.04, 0.08)]
    waypoints = [start, obj - [0, width / 2, 0], grasped, placed, placed + retreat]
    lift = np.array([0, 0, rng.uniform(0.05, 0.1)])
    angles = [0.0, rng.uniform(0.5, 0.8), rng.uniform(0.05, 0.15)]
    angles += [angles[2], rng.uniform(0.4, 0.7)]
    shares = np.array([0.3, 0.15, 0.35, 0.2]) * np.exp(rng.uniform(-0.2, 0.2, 4))
    bounds = np.round(np.concatenate([[0], np.cumsum(shares) / shares.sum()]) * n).astype(int)
    moving = rng.uniform(0.7, 0.95, 4)  # share of each phase spent moving, then a hold
    if profile.hold != 1.0:
        moving = 1.0 - np.clip(profile.hold * (1.0 - moving), 0.0, 0.9)
    out = {
        "p": np.zeros((n, 3)),
        "v": np.zeros((n, 3)),
        "th": np.zeros((n, 1)),
        "om": np.zeros((n, 1)),
        "phase": np.zeros(n, dtype=np.int64),
    }
    for k in range(4):
        rows, length = slice(bounds[k], bounds[k + 1]), bounds[k + 1] - bounds[k]
        duration = max(moving[k] * length, 1.0) * dt
        tau = np.clip(np.arange(length) * dt / duration, 0.0, 1.0)
        out["p"][rows], out["v"][rows] = _min_jerk(
            waypoints[k], waypoints[k + 1], tau, duration, lift if k == 2 else None
        )
        out["th"][rows], out["om"][rows] = _min_jerk(
            np.array(angles[k : k + 1]), np.array(angles[k + 1 : k + 2]), tau, duration
        )
        out["phase"][rows] = k
    # mirror plane: the object's midplane, at the pick area before transport, then the place area
    out["mirror_y"] = np.where(out["phase"] < 2, obj[1], place[1])[:, None]
    out["held"] = held
    return out


def _follower_target(rng: np.random.Generator, leader: dict[str, np.ndarray]) -> np.ndarray:
    """The coordination law ``q* (n, 4)`` (xyz, jaw) of the module docstring, with per-episode
    style constants (lag, lead, yaw gain, sag, grip tightening)."""
    tau_r, tau_g, psi_max = rng.uniform(0.1, 0.25), rng.uniform(0.05, 0.15), rng.uniform(0.2, 0.4)
    sag, tighten = rng.uniform(0.05, 0.15), rng.uniform(0.3, 0.6)
    p, v, th, om, phase = (leader[k] for k in ("p", "v", "th", "om", "phase"))
    speed = np.linalg.norm(v, axis=1, keepdims=True)

    def mirrored(q: np.ndarray) -> np.ndarray:
        return np.hstack([q[:, :1], 2 * leader["mirror_y"] - q[:, 1:2], q[:, 2:]])

    psi = psi_max * np.tanh(v[:, :1] / _V0)
    held = leader["held"]
    carry = p + np.hstack([-held * np.sin(psi), held * np.cos(psi), -sag * speed**2])
    by_phase = [phase[:, None] == k for k in range(4)]
    target = np.select(
        by_phase, [mirrored(p - tau_r * v), mirrored(p + tau_g * v), carry, mirrored(p - tau_r * v)]
    )
    jaw = np.select(
        by_phase[:3],
        [th + tau_g * om, th + tau_g * om, th * (1 - tighten * np.tanh(speed / _V0))],
        np.maximum(th - tau_r * om, 0.0),
    )
    return np.hstack([target, jaw])


def _track(target: np.ndarray, omega: float, dt: float) -> np.ndarray:
    """Critically damped 2nd-order tracking of ``target (T, c)``, exact zero-order-hold steps."""
    decay = np.exp(-omega * dt)
    a = decay * np.array([[1 + omega * dt, dt], [-(omega**2) * dt, 1 - omega * dt]])
    state = np.stack([target[0], np.zeros(target.shape[1])])  # position, velocity
    out = np.empty_like(target)
    for i, goal in enumerate(target):
        out[i] = state[0]
        state = a @ (state - [goal, 0 * goal]) + [goal, 0 * goal]
    return out


def _tremor(rng: np.random.Generator, n: int, channels: int, dt: float) -> np.ndarray:
    """Unit-RMS physiological tremor ``(n, channels)``: two 8-12 Hz sinusoids per channel."""
    freq = rng.uniform(8.0, 12.0, (2, channels))
    phase = rng.uniform(0.0, 2 * np.pi, (2, channels))
    t = np.arange(n)[:, None, None] * dt
    return np.sin(2 * np.pi * freq * t + phase).sum(axis=1)


def make_coupled_limb_benchmark(
    n_episodes: int = 8,
    samples_per_episode: int = 1000,
    dt: float = 0.01,
    noise_std: float | tuple[float, float] = (0.002, 0.0005),
    tremor_std: float | tuple[float, float] = (0.001, 0.0005),
    seed: int = 0,
    n_inputs: int = 3,
    n_outputs: int = 3,
    profile: OperatorProfile | str = "nominal",
) -> CoupledLimbData:
    """Generates the benchmark described in the module docstring.

    Args:
        n_episodes: episodes (ids ``0..n_episodes-1``).
        samples_per_episode: samples per episode (at ``dt``).
        dt: sample time in s.
        noise_std: measurement noise std, ``(leader, follower)`` or one value for both (m; rad).
        tremor_std: tremor RMS per channel, ``(leader, follower)`` or one value for both.
        seed: episode ``k`` depends only on ``seed`` and ``k`` (not on the noise levels).
        n_inputs: 3 (leader xyz) or 4 (xyz + jaw angle).
        n_outputs: 3 (follower xyz) or 4 (xyz + jaw angle).
        profile: an :class:`OperatorProfile` or a name in :data:`PROFILES`; its ``speed``
            divides the samples each episode's task takes (``samples_per_episode`` stays the
            number of samples, the rest is a final hold).
    """
    if isinstance(profile, str):
        if profile not in PROFILES:
            raise ValueError(f"unknown operator profile {profile!r}; valid: {sorted(PROFILES)}")
        profile = PROFILES[profile]
    if n_inputs not in (3, 4) or n_outputs not in (3, 4):
        raise ValueError(f"n_inputs and n_outputs must be 3 or 4, got {n_inputs}, {n_outputs}")
    if n_episodes < 1 or samples_per_episode < 20 or not dt > 0:
        raise ValueError(
            f"need n_episodes >= 1, samples_per_episode >= 20 and dt > 0, got "
            f"{n_episodes}, {samples_per_episode}, {dt}"
        )
    noise = profile.noise * np.broadcast_to(np.asarray(noise_std, dtype=float), (2,))
    tremor = profile.tremor * np.broadcast_to(np.asarray(tremor_std, dtype=float), (2,))
    if (noise < 0).any() or (tremor < 0).any():
        raise ValueError(f"noise_std and tremor_std must be >= 0, got {noise_std}, {tremor_std}")
    parts = []
    for rng in map(np.random.default_rng, np.random.SeedSequence(seed).spawn(n_episodes)):
        task = min(samples_per_episode, max(20, round(samples_per_episode / profile.speed)))
        leader = _leader(rng, task, dt, profile)
        if task < samples_per_episode:  # a faster operator holds the final pose
            leader = {
                k: np.concatenate([v, np.repeat(v[-1:], samples_per_episode - task, 0)])
                if isinstance(v, np.ndarray)
                else v
                for k, v in leader.items()
            }
            leader["v"][task:] = 0.0
            leader["om"][task:] = 0.0
        follower = _track(_follower_target(rng, leader), 2 * np.pi * rng.uniform(2.5, 4.0), dt)
        x_clean = np.hstack([leader["p"], leader["th"]]) + tremor[0] * _tremor(
            rng, samples_per_episode, 4, dt
        )
        y_clean = follower + tremor[1] * _tremor(rng, samples_per_episode, 4, dt)
        x = x_clean + noise[0] * rng.standard_normal(x_clean.shape)
        y = y_clean + noise[1] * rng.standard_normal(y_clean.shape)
        parts.append(
            (
                x[:, :n_inputs],
                y[:, :n_outputs],
                x_clean[:, :n_inputs],
                y_clean[:, :n_outputs],
                leader["phase"],
            )
        )
    x, y, x_clean, y_clean, phase = (np.concatenate(column) for column in zip(*parts, strict=True))
    return CoupledLimbData(
        x=torch.from_numpy(x),
        y=torch.from_numpy(y),
        x_clean=torch.from_numpy(x_clean),
        y_clean=torch.from_numpy(y_clean),
        episode_index=torch.arange(n_episodes).repeat_interleave(samples_per_episode),
        phase=torch.from_numpy(phase),
        time=torch.arange(samples_per_episode).repeat(n_episodes).to(torch.float64) * dt,
        dt=float(dt),
        input_names=_CHANNELS[:n_inputs],
        output_names=_CHANNELS[:n_outputs],
    )
