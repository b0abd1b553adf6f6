"""Which simulator signals a model reads and writes, from the feature names in its metadata.

A checkpoint written by ``it2pf-train`` (or :mod:`torch_it2pf.assist.experiment`) records the
LeRobot features it was fitted on (:mod:`torch_it2pf.data.recording`): ``input_features`` /
``output_features`` (keys) and ``input_names`` / ``output_names`` (element names). In the loop:

* input ``action`` elements ``leader_<c>`` read the leader's commanded target (what the
  operator's interface reads); ``observation.leader_ee`` elements ``<c>`` its measured pose;
* output ``action`` elements ``follower_<c>`` (the commanded target) or ``observation.follower_ee``
  elements ``<c>`` (the reached pose, a poorer command: see ``trainers/assist/README.md``) are
  written into component ``c`` of the follower's target.

Follower components the model does not predict (the tools' roll) keep the follower's pose at the
start of the episode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["INPUT_SOURCES", "OUTPUT_KEYS", "SignalMap"]

INPUT_SOURCES = {"action": "leader_target", "observation.leader_ee": "leader_pose"}
OUTPUT_KEYS = ("action", "observation.follower_ee")


def _components(metadata: dict, role: str, key_field: str, names_field: str, valid: tuple,
                width: int, target_names: tuple[str, ...]) -> tuple[str, tuple[int, ...]]:
    keys, names = metadata.get(key_field), metadata.get(names_field)
    if not keys or not names:
        raise ValueError(f"model metadata lacks {key_field!r} / {names_field!r}: train it with "
                         "it2pf-train, or set model.metadata to the LeRobot feature keys and "
                         "element names it was fitted on")
    keys = [keys] if isinstance(keys, str) else list(keys)
    if len(keys) != 1 or keys[0] not in valid:
        raise ValueError(f"{key_field} must be one of {list(valid)} for assistance, got {keys}")
    key, names = keys[0], [str(n).removeprefix(f"{keys[0]}.") for n in names]
    if len(names) != width:
        raise ValueError(f"{names_field} has {len(names)} names but the model has {width} "
                         f"{role}s")
    prefix = f"{'leader' if role == 'input' else 'follower'}_" if key == "action" else ""
    index = []
    for name in names:
        if not name.startswith(prefix) or name.removeprefix(prefix) not in target_names:
            raise ValueError(f"{role} element {name!r} of {key} is not a component of the "
                             f"{prefix.rstrip('_') or key} target {list(target_names)}")
        index.append(target_names.index(name.removeprefix(prefix)))
    return key, tuple(index)


@dataclass(frozen=True)
class SignalMap:
    """Model input and output components in the environment's target vectors.

    Attributes:
        input_source: ``"leader_target"`` (commanded) or ``"leader_pose"`` (measured).
        input_index: ``(n,)`` indices into the leader's target components.
        output_index: ``(p,)`` indices into the follower's target components.
        follower_dim: length of the follower's target.
        output_key: the LeRobot feature the outputs come from.
    """

    input_source: str
    input_index: tuple[int, ...]
    output_index: tuple[int, ...]
    follower_dim: int
    output_key: str = "action"

    @classmethod
    def from_metadata(cls, metadata: dict, target_names: dict[str, tuple[str, ...]],
                      n_inputs: int, n_outputs: int) -> SignalMap:
        """Resolve a model's metadata against an environment's ``target_names``.

        Raises:
            ValueError: naming the missing or unknown feature or element.
        """
        in_key, in_idx = _components(metadata, "input", "input_features", "input_names",
                                     tuple(INPUT_SOURCES), n_inputs, target_names["leader"])
        out_key, out_idx = _components(metadata, "output", "output_features", "output_names",
                                       OUTPUT_KEYS, n_outputs, target_names["follower"])
        if len(set(out_idx)) != len(out_idx):
            raise ValueError(f"output names repeat a follower component: {out_idx}")
        return cls(INPUT_SOURCES[in_key], in_idx, out_idx, len(target_names["follower"]),
                   out_key)

    def model_input(self, leader_target: np.ndarray | None,
                    obs: dict[str, np.ndarray]) -> np.ndarray | None:
        """The model's input ``(n,)`` at this step; None when the leader sample is missing."""
        source = leader_target if self.input_source == "leader_target" else obs.get("leader_pose")
        return None if source is None else np.asarray(source, dtype=np.float64)[
            list(self.input_index)]

    def compose(self, y: np.ndarray, default: np.ndarray) -> np.ndarray:
        """The follower's full target: ``default (d,)`` with the predicted ``y (p,)`` written in."""
        target = np.array(default, dtype=np.float64)
        if target.shape != (self.follower_dim,):
            raise ValueError(f"default must have shape ({self.follower_dim},), got {target.shape}")
        target[list(self.output_index)] = y
        return target

    def predicted(self, target: np.ndarray) -> np.ndarray:
        """The model-predicted components ``(..., p)`` of follower targets ``(..., d)``."""
        return np.asarray(target)[..., list(self.output_index)]
