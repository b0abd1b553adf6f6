"""Offscreen rendering without a display: pick MuJoCo's EGL backend before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is imported; its default (GLFW) needs a display
and aborts on a headless machine. Importing any :mod:`torch_it2pf.sim` module first runs
:func:`choose_gl_backend`, so ``it2pf-assist --frames``, the snapshots, the LeRobot sim robot's
cameras and every other renderer here work on a server as on a desktop. A ``MUJOCO_GL`` set by
the user is always kept.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

__all__ = ["choose_gl_backend", "require_renderer_backend"]


def choose_gl_backend() -> str | None:
    """Set ``MUJOCO_GL`` on Linux when neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` is set,
    ``MUJOCO_GL`` is unset and mujoco is not imported yet: ``egl`` if libEGL is installed, else
    ``osmesa`` if libOSMesa is (mujoco fails to import with a backend whose library is missing).
    Returns the backend in force (None: MuJoCo's default)."""
    chosen = os.environ.get("MUJOCO_GL") or None
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if (
        chosen is None
        and headless
        and sys.platform.startswith("linux")
        and "mujoco" not in sys.modules
    ):
        for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
            if ctypes.util.find_library(library):
                os.environ["MUJOCO_GL"] = chosen = backend
                break
    return chosen


def require_renderer_backend() -> None:
    """Raise a ``RuntimeError`` that says what to do when rendering would need a display that
    is not there (mujoco was imported, with its GLFW default, before :mod:`torch_it2pf.sim`, or
    neither libEGL nor libOSMesa is installed)."""
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if headless and sys.platform.startswith("linux") and not os.environ.get("MUJOCO_GL"):
        raise RuntimeError(
            "no display and no headless MuJoCo backend: install libEGL (e.g. "
            "Debian's libegl1) or libOSMesa, and set MUJOCO_GL=egl (or osmesa) "
            "if mujoco is imported before torch_it2pf.sim"
        )


choose_gl_backend()
