"""Offscreen pictures of a scripted episode (headless too: :mod:`torch_it2pf.sim.headless`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from torch_it2pf.sim.env import TeleopEnv
from torch_it2pf.sim.operators.scripted import ScriptedOperator

__all__ = ["episode_snapshots", "save_png"]


def episode_snapshots(
    env: TeleopEnv,
    operator: ScriptedOperator,
    camera: str = "overview",
    width: int = 480,
    height: int = 360,
    seed: int | None = None,
) -> np.ndarray:
    """Side-by-side renders of one episode: start, both limbs holding the lifted object, end.

    Args:
        env: the environment (reset here).
        operator: its operator (reset here).
        camera: camera name of the scene.
        width, height: size of each panel (pixels).
        seed: passed to ``env.reset``.

    Returns:
        RGB image of shape ``(height, 3 * width, 3)``, uint8.
    """
    obs = env.reset(seed)
    operator.reset(obs, env.layout())
    panels = [env.render(camera, width, height)]
    held_since, start_z = None, obs["object_pose"][2]
    while not operator.done:
        obs = env.step(*operator(obs))
        if all(env.in_contact()) and obs["object_pose"][2] > start_z + 0.02:
            held_since = obs["time"] if held_since is None else held_since
            if len(panels) == 1 and obs["time"] - held_since > 0.3:
                panels.append(env.render(camera, width, height))
        else:
            held_since = None
    if len(panels) == 1:
        panels.append(np.zeros_like(panels[0]))
    panels.append(env.render(camera, width, height))
    return np.concatenate(panels, axis=1)


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an RGB uint8 image as PNG (parent folders are created)."""
    import matplotlib.image

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(path, image)
    return path
