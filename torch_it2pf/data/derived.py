"""Derived features: end-effector positions from joint states by forward kinematics.

A joint-space dataset (e.g. a bimanual arm whose ``observation.state`` holds both arms' joints) can
be learnt in task space: :class:`ForwardKinematicsFeature` builds a ``pytorch_kinematics``
serial chain from an MJCF file (with its ``<include>`` files and assets, as MuJoCo resolves them)
or a URDF file (``package://`` or relative mesh paths are fine: meshes are not read), ending at a
configurable link, body or site (:mod:`torch_it2pf.sim.descriptions`), and maps the selected joint
columns ``(N, dof)`` to the end-effector position ``(N, 3)`` (``x, y, z`` in the model's root
frame, the model's length unit) in float64. The derived feature then behaves like a dataset
feature named ``name``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from torch_it2pf.data.selection import ColumnSelection, resolve_selection, select_columns

__all__ = ["ForwardKinematicsFeature", "build_serial_chain"]

_CHUNK = 65536


def build_serial_chain(model: str | Path, end_link: str):
    """A float64 ``pytorch_kinematics.SerialChain`` from the model file's root to ``end_link``
    (see :func:`torch_it2pf.sim.descriptions.load_serial_chain`: MJCF includes and assets are
    resolved like MuJoCo does, URDF mesh paths are never opened).

    Raises:
        ValueError: if the file is missing, of an unknown type, does not parse, or has no frame
            ``end_link`` (the message lists the candidates).
    """
    from torch_it2pf.sim.descriptions import load_serial_chain

    return load_serial_chain(model, end_link)


class ForwardKinematicsFeature:
    """End-effector position of a serial chain, computed from joint columns of a dataset.

    Args:
        name: key of the derived feature (no ``.`` or brackets), e.g. ``left_ee``.
        model: path of an MJCF or URDF file (a robot description as shipped, includes and all).
        joints: selection spec of the joint columns in chain order, e.g.
            ``observation.state[0:7]`` (see :mod:`torch_it2pf.data.selection`).
        end_link: link, body or site where the chain ends (our MJCF arms: site ``ee``).
        features: the dataset's feature table, to resolve ``joints`` against.

    Raises:
        ValueError: on a bad name, model, end link or joint selection, or when the number of
            selected columns differs from the chain's degrees of freedom.
    """

    names = ("x", "y", "z")

    def __init__(
        self, name: str, model: str | Path, joints: str, end_link: str, features: dict[str, dict]
    ) -> None:
        if not name or any(c in name for c in ".[],") or name in features:
            raise ValueError(
                f"derived feature name {name!r} must be non-empty, without '.', "
                "'[', ']' or ',', and differ from the dataset's features"
            )
        self.name, self.model, self.end_link = name, str(model), end_link
        self.chain = build_serial_chain(model, end_link)
        self.joints: list[ColumnSelection] = resolve_selection(joints, features)
        joint_names = self.chain.get_joint_parameter_names()
        width = sum(len(s.indices) for s in self.joints)
        if width != len(joint_names):
            raise ValueError(
                f"derived feature {name!r}: the chain of {model} to {end_link!r} has "
                f"{len(joint_names)} joints ({', '.join(joint_names)}) but joints "
                f"{joints!r} selects {width} columns"
            )

    @property
    def keys(self) -> list[str]:
        """Dataset features the joints are read from."""
        return list(dict.fromkeys(s.key for s in self.joints))

    def spec(self) -> dict:
        """Feature-table entry of the derived feature."""
        return {"dtype": "float64", "shape": (3,), "names": list(self.names)}

    def compute(self, columns: dict[str, np.ndarray]) -> np.ndarray:
        """End-effector positions ``(N, 3)`` from ``{key: (N, size)}`` dataset columns."""
        q = select_columns(columns, self.joints)
        if not np.all(np.isfinite(q)):
            raise ValueError(f"derived feature {self.name!r}: the joint columns hold NaN or inf")
        out = np.empty((q.shape[0], 3))
        with torch.no_grad():
            for start in range(0, q.shape[0], _CHUNK):
                th = torch.from_numpy(q[start : start + _CHUNK])
                out[start : start + _CHUNK] = (
                    self.chain.forward_kinematics(th).get_matrix()[:, :3, 3].numpy()
                )
        return out

    def to_dict(self) -> dict:
        """The config that re-creates this feature."""
        return {
            "model": self.model,
            "joints": ",".join(s.spec for s in self.joints),
            "end_link": self.end_link,
        }
