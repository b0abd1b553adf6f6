"""Scene files, limb descriptions and limb-only MJCF for pytorch-kinematics.

The scenes live in ``torch_it2pf/sim/assets``: ``hand_foot_{ball,block,conveyor}.xml`` (two
Panda-like arms with contact plates, :file:`panda.xml` attached twice) and ``peg_transfer.xml``
(two RCM laparoscopic tools, :file:`rcm_tool.xml` attached twice). Both limbs of a scene are
attached with MJCF ``<attach>`` under a name prefix; :func:`limb_mjcf` writes the same limb file
attached at the same mount pose, alone, so ``pk.build_chain_from_mjcf`` sees exactly the numbers
MuJoCo simulates.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["ASSETS", "SCENE_FILES", "LimbSpec", "limb_mjcf", "limbs_for", "load_model"]

ASSETS = Path(__file__).resolve().with_name("assets")

SCENE_FILES = {
    "ball": "hand_foot_ball.xml",
    "block": "hand_foot_block.xml",
    "conveyor": "hand_foot_conveyor.xml",
    "peg_transfer": "peg_transfer.xml",
}


@dataclass(frozen=True)
class LimbSpec:
    """One limb of a scene.

    Attributes:
        role: ``"leader"`` (foot arm / main tool) or ``"follower"`` (hand arm / assistant tool).
        prefix: name prefix of the limb in the scene (``"left_"`` or ``"right_"``).
        kind: ``"arm"`` (7 joints, plate) or ``"tool"`` (yaw, pitch, insertion, roll, two jaws).
        model_file: limb MJCF in :data:`ASSETS`.
        root_body: name of the limb's root body inside ``model_file``.
    """

    role: str
    prefix: str
    kind: str
    model_file: str
    root_body: str

    @property
    def ee_site(self) -> str:
        """Name of the end-effector site in the scene."""
        return f"{self.prefix}ee"

    @property
    def jaw_joints(self) -> tuple[str, ...]:
        """Jaw joint names (tools only), opening angle ``theta = q_a + q_b``."""
        return (f"{self.prefix}jaw_a", f"{self.prefix}jaw_b") if self.kind == "tool" else ()


_ARMS = (
    LimbSpec("leader", "right_", "arm", "panda.xml", "link0"),
    LimbSpec("follower", "left_", "arm", "panda.xml", "link0"),
)
_TOOLS = (
    LimbSpec("leader", "left_", "tool", "rcm_tool.xml", "rcm"),
    LimbSpec("follower", "right_", "tool", "rcm_tool.xml", "rcm"),
)


def limbs_for(task: str) -> tuple[LimbSpec, LimbSpec]:
    """``(leader, follower)`` limb specs of a task's scene."""
    if task not in SCENE_FILES:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(SCENE_FILES)}")
    return _TOOLS if task == "peg_transfer" else _ARMS


def load_model(task: str) -> mujoco.MjModel:
    """Compile a task's scene."""
    limbs_for(task)
    return mujoco.MjModel.from_xml_path(str(ASSETS / SCENE_FILES[task]))


def limb_mjcf(model: mujoco.MjModel, limb: LimbSpec) -> str:
    """Limb-only MJCF: the limb file attached alone at its mount pose in ``model``.

    Args:
        model: a compiled scene in which the limb's root body is a child of the world.
        limb: which limb.

    Returns:
        An MJCF string without free joints, for ``pk.build_chain_from_mjcf``; its world frame is
        the scene's world frame and its joint, body and site names carry the limb's prefix.
    """
    body = model.body(f"{limb.prefix}{limb.root_body}")
    if body.parentid[0] != 0:
        raise ValueError(f"{body.name} must be a child of the world body")
    pos = " ".join(repr(float(v)) for v in np.asarray(body.pos))
    quat = " ".join(repr(float(v)) for v in np.asarray(body.quat))
    path = ASSETS / limb.model_file
    return (
        f'<mujoco model="{limb.prefix}limb">\n'
        f'  <compiler angle="radian"/>\n'
        f'  <asset><model name="limb" file="{path}"/></asset>\n'
        f'  <worldbody><frame pos="{pos}" quat="{quat}">\n'
        f'    <attach model="limb" body="{limb.root_body}" prefix="{limb.prefix}"/>\n'
        f"  </frame></worldbody>\n"
        f"</mujoco>\n"
    )
