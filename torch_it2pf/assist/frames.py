"""Frame strips of closed-loop episodes (offscreen MuJoCo rendering, with or without a display).

:class:`FrameRecorder` is an ``on_step`` callback of :func:`torch_it2pf.assist.runner.run_episode`
that renders every ``every``-th step; :meth:`FrameRecorder.save_strip` writes evenly spaced frames
(first and last included) side by side, titled with their time, as a PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from torch_it2pf.sim.env import CONTROL_DT, TeleopEnv

__all__ = ["FrameRecorder"]


class FrameRecorder:
    """Keeps rendered frames of one episode.

    Args:
        every: render every this many control steps (>= 1).
        camera: scene camera name.
        width, height: frame size (pixels).

    Attributes:
        frames: ``(step, image (height, width, 3) uint8)`` pairs in order.
    """

    def __init__(
        self, every: int = 50, camera: str = "overview", width: int = 320, height: int = 240
    ) -> None:
        if every < 1 or width < 1 or height < 1:
            raise ValueError(
                f"every, width and height must be >= 1, got {every}, {width}, {height}"
            )
        self.every, self.camera, self.width, self.height = every, camera, width, height
        self.frames: list[tuple[int, np.ndarray]] = []

    def __call__(self, env: TeleopEnv, step: int) -> None:
        """Render step ``step`` if it is a multiple of ``every``."""
        if step % self.every == 0:
            self.frames.append((step, env.render(self.camera, self.width, self.height)))

    def save_strip(self, path: str | Path, panels: int = 5, title: str = "") -> Path:
        """Write ``panels`` evenly spaced frames side by side as a PNG at ``path``.

        Raises:
            ValueError: if nothing was recorded or ``panels < 1``.
        """
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from torch_it2pf.training.plots import save_figure

        if not self.frames or panels < 1:
            raise ValueError(
                f"need recorded frames and panels >= 1 (have {len(self.frames)} "
                f"frames, panels = {panels})"
            )
        picks = np.unique(np.linspace(0, len(self.frames) - 1, panels).round().astype(int))
        fig, axes = plt.subplots(1, len(picks), figsize=(2.6 * len(picks), 2.3), squeeze=False)
        for ax, i in zip(axes[0], picks, strict=True):
            step, image = self.frames[i]
            ax.imshow(image)
            ax.set_title(f"t = {(step + 1) * CONTROL_DT:.1f} s", fontsize=9)
            ax.axis("off")
        if title:
            fig.suptitle(title, fontsize=10)
        return save_figure(fig, path, dpi=100)
