"""Serial kinematic chains from robot descriptions as users have them, by file path.

* **MJCF** (``.xml``, ``.mjcf``) is read with ``mujoco.MjSpec.from_file``, so ``<include>`` files,
  ``<compiler meshdir/texturedir>`` and mesh assets resolve the way MuJoCo resolves them (relative
  to the model file). Joints of bodies that are not ancestors of the end frame (a free-floating
  object, the other arm's fingers) are removed, because pytorch-kinematics reads only hinge and
  slide joints; the result is written as one self-contained MJCF string (absolute asset
  directories) for ``pk.build_chain_from_mjcf``. The end frame is a body or a site.
* **URDF** (``.urdf``) is parsed by ``pk.build_chain_from_urdf``; mesh file names (``package://``
  or relative) are kept as strings and never opened, so a description works without its meshes.
  The end frame is a link.

Unknown end frames raise ``ValueError`` listing the candidates.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytorch_kinematics as pk
import torch

import torch_it2pf.sim.kinematics  # noqa: F401  (re-keys pk's MJCF joint-type map)

__all__ = ["MJCF_SUFFIXES", "URDF_SUFFIXES", "load_serial_chain", "mjcf_for_chain"]

MJCF_SUFFIXES = (".xml", ".mjcf")
URDF_SUFFIXES = (".urdf",)
_CHAIN_JOINTS = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)


def _candidates(names: list[str], limit: int = 60) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names) - limit} more)" if len(names) > limit else "")


def mjcf_for_chain(path: str | Path, end_frame: str) -> str:
    """Self-contained MJCF of the model at ``path`` whose only joints lie on ``end_frame``'s path.

    Args:
        path: MJCF file; its includes and assets are resolved relative to it.
        end_frame: name of a body or site.

    Raises:
        ValueError: if the file does not compile, ``end_frame`` is neither a body nor a site (the
            message lists them), or a body on the path has a free or ball joint or several joints.
    """
    path = Path(path).resolve()
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as err:  # mujoco raises ValueError or its own error types
        raise ValueError(f"cannot read MJCF {path}: {err}") from err
    body = spec.body(end_frame)
    site = None if body is not None else spec.site(end_frame)
    if body is None and site is None:
        bodies = [b.name for b in spec.bodies if b.name and b.name != "world"]
        sites = [s.name for s in spec.sites if s.name]
        raise ValueError(
            f"{path} has no link, body or site {end_frame!r}; set end_link to one "
            f"of its bodies and sites: {_candidates(bodies + sites)}"
        )
    node = body if body is not None else site.parent
    on_path = set()
    while node is not None and node.name != "world":
        on_path.add(node.name)
        node = node.parent
    for joint in list(spec.joints):
        if joint.parent.name not in on_path:
            spec.delete(joint)
        elif joint.type not in _CHAIN_JOINTS:
            raise ValueError(
                f"{path}: joint {joint.name!r} of body {joint.parent.name!r} on the "
                f"chain to {end_frame!r} is {joint.type.name}; only hinge and slide "
                "joints have a forward kinematics from joint positions"
            )
    for name in on_path:
        if len(spec.body(name).joints) > 1:
            raise ValueError(
                f"{path}: body {name!r} on the chain to {end_frame!r} has several "
                "joints, which pytorch-kinematics cannot represent"
            )
    # Keyframes no longer match the reduced qpos; actuators, tendons, equalities and sensors may
    # name removed joints, and kinematics needs none of them.
    for element in (*spec.keys, *spec.actuators, *spec.tendons, *spec.equalities, *spec.sensors):
        spec.delete(element)
    base = Path(spec.modelfiledir or path.parent)
    spec.meshdir = str((base / spec.meshdir).resolve())
    spec.texturedir = str((base / spec.texturedir).resolve())
    try:
        spec.compile()
    except Exception as err:
        raise ValueError(f"cannot compile MJCF {path}: {err}") from err
    return spec.to_xml()


def load_serial_chain(path: str | Path, end_frame: str) -> pk.SerialChain:
    """A float64 ``pytorch_kinematics.SerialChain`` from the description's root to ``end_frame``.

    Args:
        path: MJCF (:data:`MJCF_SUFFIXES`) or URDF (:data:`URDF_SUFFIXES`) file.
        end_frame: MJCF body or site, or URDF link, where the chain ends.

    Raises:
        ValueError: if the file is missing, of another type, does not parse, or has no such frame
            (the message lists the candidates).
    """
    path = Path(path)
    if not path.is_file():
        where = "" if path.is_absolute() else f" (relative to the working directory {Path.cwd()})"
        raise ValueError(
            f"robot description {path} does not exist{where}; give the path of an "
            "MJCF (.xml) or URDF (.urdf) file"
        )
    suffix = path.suffix.lower()
    if suffix in MJCF_SUFFIXES:
        xml = mjcf_for_chain(path, end_frame)
        chain = pk.build_chain_from_mjcf(xml)
    elif suffix in URDF_SUFFIXES:
        try:
            chain = pk.build_chain_from_urdf(path.read_bytes())
        except Exception as err:  # the URDF parser raises assorted types
            raise ValueError(f"cannot parse URDF {path}: {err}") from err
        links = chain.get_link_names()
        if end_frame not in links:
            raise ValueError(
                f"{path} has no link, body or site {end_frame!r}; set end_link to "
                f"one of its links: {_candidates(links)}"
            )
    else:
        raise ValueError(
            f"robot description {path} must be MJCF ({', '.join(MJCF_SUFFIXES)}) "
            f"or URDF ({', '.join(URDF_SUFFIXES)}), got suffix {suffix!r}"
        )
    return pk.SerialChain(chain, end_frame).to(dtype=torch.float64)
