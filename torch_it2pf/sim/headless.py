"""Offscreen rendering without a display: pick MuJoCo's EGL backend before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is imported; its default (GLFW) needs a display
and aborts on a headless machine. Importing any :mod:`torch_it2pf.sim` module first runs
:func:`choose_gl_backend`, so ``it2pf-assist --frames``, the snapshots, the LeRobot sim robot's
cameras and every other renderer here work on a server as on a desktop. A ``MUJOCO_GL`` set by
the user is always kept.
"""

from __future__ import annotations

import os
import sys

__all__ = ["choose_gl_backend", "require_renderer_backend"]


def choose_gl_backend() -> str | None:
    """Set ``MUJOCO_GL=egl`` on Linux when neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` is set,
    ``MUJOCO_GL`` is unset and mujoco is not imported yet; returns the backend in force (None:
    MuJoCo's default)."""
    chosen = os.environ.get("MUJOCO_GL") or None
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if chosen is None and headless and sys.platform.startswith("linux") \
            and "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = chosen = "egl"
    return chosen


def require_renderer_backend() -> None:
    """Raise a ``RuntimeError`` that says what to do when rendering would need a display that
    is not there (mujoco was imported, with its GLFW default, before :mod:`torch_it2pf.sim`)."""
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if headless and sys.platform.startswith("linux") and not os.environ.get("MUJOCO_GL"):
        raise RuntimeError("no display, and mujoco was imported before torch_it2pf.sim could "
                           "choose its headless backend; set MUJOCO_GL=egl (or osmesa) in the "
                           "environment, or import torch_it2pf.sim before mujoco")


choose_gl_backend()
