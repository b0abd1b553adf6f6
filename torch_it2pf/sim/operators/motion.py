"""Human-like motion primitives: minimum-jerk blending, physiological tremor, sensor noise."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["LimbNoise", "Tremor", "min_jerk", "phase_timer"]


def min_jerk(s: np.ndarray | float) -> np.ndarray | float:
    """Minimum-jerk time scaling ``10 s^3 - 15 s^4 + 6 s^5`` on ``s`` clipped to ``[0, 1]``.

    The point-to-point movement of least integrated squared jerk with zero end velocity and
    acceleration (Flash & Hogan 1985) is ``x0 + (x1 - x0) * min_jerk(t / T)``.
    """
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def phase_timer(
    rng: np.random.Generator,
    tempo: tuple[float, float] = (0.9, 1.1),
    spread: tuple[float, float] = (0.85, 1.15),
) -> Callable[[float], float]:
    """Per-episode timing variation: ``base -> base * tempo * u`` with a fresh ``u`` per call.

    Args:
        rng: generator; ``tempo`` is drawn once here, ``u`` at every call.
        tempo: range of the episode's overall speed factor.
        spread: range of the per-phase factor.
    """
    speed = rng.uniform(*tempo)
    return lambda base: float(base * speed * rng.uniform(*spread))


class Tremor:
    """Physiological tremor: a narrow-band oscillation in 8-12 Hz with a slow envelope.

    Each component is the sum of ``n`` sinusoids with frequencies drawn in ``band`` and random
    phases, scaled so the per-component RMS equals ``rms``, times a slow envelope
    ``1 + 0.4 sin(2 pi f_e t + phi)`` with ``f_e`` in 0.1-0.4 Hz.

    Args:
        rng: generator the parameters are drawn from.
        rms: per-component RMS amplitude, shape ``(dim,)``.
        band: frequency band (Hz).
        n: sinusoids per component.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        rms: np.ndarray,
        band: tuple[float, float] = (8.0, 12.0),
        n: int = 3,
    ) -> None:
        self.rms = np.asarray(rms, dtype=np.float64)
        dim = self.rms.shape[0]
        self.freq = rng.uniform(band[0], band[1], size=(n, dim))
        self.phase = rng.uniform(0.0, 2 * np.pi, size=(n, dim))
        self.env_freq = rng.uniform(0.1, 0.4, size=dim)
        self.env_phase = rng.uniform(0.0, 2 * np.pi, size=dim)
        # n unit sinusoids have RMS sqrt(n / 2); the envelope's mean square is 1 + 0.4^2 / 2.
        self._scale = self.rms / np.sqrt(n / 2.0 * (1.0 + 0.08))

    def __call__(self, t: float) -> np.ndarray:
        """Tremor displacement at time ``t`` (s), shape ``(dim,)``."""
        carrier = np.sin(2 * np.pi * self.freq * t + self.phase).sum(axis=0)
        envelope = 1.0 + 0.4 * np.sin(2 * np.pi * self.env_freq * t + self.env_phase)
        return self._scale * envelope * carrier


@dataclass(frozen=True)
class LimbNoise:
    """Tremor RMS and white sensor-noise standard deviation of one limb's command.

    Attributes:
        tremor: per-component tremor RMS, shape ``(dim,)``.
        sensor: per-component sensor-noise std, shape ``(dim,)``.
    """

    tremor: np.ndarray
    sensor: np.ndarray

    def __post_init__(self) -> None:
        t, s = np.asarray(self.tremor), np.asarray(self.sensor)
        if t.shape != s.shape or t.ndim != 1:
            raise ValueError(
                f"tremor and sensor must be 1-D of one shape, got {t.shape} and {s.shape}"
            )
        if np.any(t < 0) or np.any(s < 0):
            raise ValueError("noise amplitudes must be non-negative")
