"""Checkpoints as a directory holding ``model.safetensors`` (tensors) and ``config.json``.

Nothing is pickled. ``config.json`` records the format version, the model kind, the model's config
dataclass as a dict, free-form ``extra`` metadata (feature dims, sample time, ...) and a manifest of
tensor names and shapes, so a checkpoint whose two files do not belong together is caught on load.
Every failure to load raises :class:`CheckpointError` (a :class:`ValueError`) saying what is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import Tensor

__all__ = [
    "CONFIG_FILE",
    "FORMAT_VERSION",
    "TENSORS_FILE",
    "CheckpointError",
    "check_tensor_shapes",
    "load_checkpoint",
    "save_checkpoint",
]

FORMAT_VERSION = 1
CONFIG_FILE = "config.json"
TENSORS_FILE = "model.safetensors"


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, of the wrong kind or of another format version."""


def save_checkpoint(
    path: str | Path,
    kind: str,
    config: dict,
    tensors: dict[str, Tensor],
    extra: dict | None = None,
) -> Path:
    """Writes a checkpoint directory (created if needed) and returns its path.

    Args:
        path: checkpoint directory.
        kind: model kind, e.g. ``"neural_network"``; checked by :func:`load_checkpoint`.
        config: JSON-serialisable config (``dataclasses.asdict`` of the model's config).
        tensors: named tensors; saved contiguous and detached.
        extra: JSON-serialisable metadata such as feature dims.
    """
    directory = Path(path)
    directory.mkdir(parents=True, exist_ok=True)
    flat = {name: t.detach().contiguous().clone() for name, t in tensors.items()}
    header = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "config": config,
        "extra": extra or {},
        "tensors": {name: list(t.shape) for name, t in flat.items()},
    }
    text = json.dumps(header, indent=2, sort_keys=True)  # fails before any file is written
    save_file(flat, str(directory / TENSORS_FILE))
    (directory / CONFIG_FILE).write_text(text + "\n")
    return directory


def load_checkpoint(
    path: str | Path, expected_kind: str | None = None
) -> tuple[str, dict, dict[str, Tensor], dict]:
    """Reads a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: checkpoint directory.
        expected_kind: if given, the kind the checkpoint must have.

    Returns:
        ``(kind, config, tensors, extra)``.

    Raises:
        CheckpointError: missing files, invalid JSON, wrong kind, format version mismatch,
            truncated or corrupt safetensors, tensors that disagree with the manifest.
    """
    directory = Path(path)
    if not directory.is_dir():
        raise CheckpointError(f"checkpoint directory {directory} does not exist")
    config_path, tensors_path = directory / CONFIG_FILE, directory / TENSORS_FILE
    for required in (config_path, tensors_path):
        if not required.is_file():
            raise CheckpointError(f"checkpoint {directory} is missing {required.name}")
    try:
        header = json.loads(config_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{config_path} is not valid JSON: {err}") from err
    missing = {"format_version", "kind", "config", "extra", "tensors"} - set(
        header if isinstance(header, dict) else {})
    if missing:
        raise CheckpointError(f"{config_path} lacks the field(s) {sorted(missing)}")
    if header["format_version"] != FORMAT_VERSION:
        raise CheckpointError(f"{config_path} has format version {header['format_version']}, this "
                              f"version of torch-it2pf reads version {FORMAT_VERSION}")
    kind = header["kind"]
    if expected_kind is not None and kind != expected_kind:
        raise CheckpointError(f"checkpoint {directory} holds a {kind!r} model, expected "
                              f"{expected_kind!r}")
    try:
        tensors = load_file(str(tensors_path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{tensors_path} is truncated or corrupt: {err}") from err
    check_tensor_shapes(tensors, {k: tuple(v) for k, v in header["tensors"].items()}, directory)
    return kind, header["config"], tensors, header["extra"]


def check_tensor_shapes(
    tensors: dict[str, Tensor], expected: dict[str, tuple[int, ...]], where: object
) -> None:
    """Requires ``tensors`` to hold exactly the names in ``expected``, with those shapes.

    Model loaders call it with the shapes their config implies.

    Raises:
        CheckpointError: naming the missing, unexpected or mis-shaped tensors.
    """
    missing = sorted(set(expected) - set(tensors))
    if missing:
        raise CheckpointError(f"checkpoint {where} is missing tensor(s) {missing}")
    unexpected = sorted(set(tensors) - set(expected))
    if unexpected:
        raise CheckpointError(f"checkpoint {where} has unexpected tensor(s) {unexpected}")
    for name, shape in expected.items():
        if tuple(tensors[name].shape) != tuple(shape):
            raise CheckpointError(f"checkpoint {where}: tensor {name!r} has shape "
                                  f"{tuple(tensors[name].shape)}, expected {tuple(shape)}")
