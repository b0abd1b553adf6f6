"""Checkpoints as a directory holding ``model.safetensors`` (tensors) and ``config.json``.

Nothing is pickled. ``config.json`` records the format version, the model kind, the model's config
dataclass as a dict, free-form ``extra`` metadata (feature dims, sample time, ...), a manifest of
tensor names and shapes and the SHA-256 of ``model.safetensors``, so a checkpoint whose two files
do not belong together is caught on load. Every failure to load raises :class:`CheckpointError`
(a :class:`ValueError`) saying what is wrong.

Saving is all or nothing: both files are written into a fresh sibling directory, flushed to disk,
and the directory is then swapped into place in one atomic ``renameat2(RENAME_EXCHANGE)`` (Linux);
the previous checkpoint stays loadable until the swap, and a killed save leaves either the old or
the new checkpoint, never a mix. Nothing inside an existing checkpoint directory is written to, so
a symlink planted there is never followed.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import os
import re
import secrets
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import NamedTuple

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from torch import Tensor, nn
from torch.overrides import TorchFunctionMode
from torch.utils._device import _device_constructors

__all__ = [
    "CONFIG_FILE",
    "FORMAT_VERSION",
    "TENSORS_FILE",
    "CheckpointError",
    "CheckpointHeader",
    "check_finite",
    "check_tensor_shapes",
    "load_checkpoint",
    "process_alive",
    "read_header",
    "replace_directory",
    "restore_module",
    "save_checkpoint",
    "temporary_sibling",
]

FORMAT_VERSION = 2
_READABLE_VERSIONS = (1, 2)  # version 1 (before 0.2) has no checksum
CONFIG_FILE = "config.json"
TENSORS_FILE = "model.safetensors"
_TEMP = re.compile(r"^\.(?P<name>.+)\.tmp-(?P<pid>\d+)-[0-9a-f]{8}$")
_RENAME_NOREPLACE, _RENAME_EXCHANGE = 1, 2
_BUILD_MODE_LIMITS = ("cannot be called on meta tensors", "Couldn't swap")
_MAX_CONFIG_BYTES = 16 << 20  # ours are a few kB; bounds what reading a hostile one allocates


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, of the wrong kind or of another format version."""


class CheckpointHeader(NamedTuple):
    """A checkpoint's validated ``config.json`` plus the tensor shapes its safetensors header holds.

    Attributes:
        directory: the checkpoint directory.
        kind: model kind.
        config: the model config as a dict.
        extra: free-form metadata (a dict; ``extra["metadata"]``, if present, is a dict too).
        shapes: tensor name -> shape, read from the tensor file's header (no tensor data read).
    """

    directory: Path
    kind: str
    config: dict
    extra: dict
    shapes: dict[str, tuple[int, ...]]


# ---------------------------------------------------------------------------------------- saving
def save_checkpoint(
    path: str | Path,
    kind: str,
    config: dict,
    tensors: dict[str, Tensor],
    extra: dict | None = None,
) -> Path:
    """Writes a checkpoint directory atomically and returns its path.

    An existing checkpoint at ``path`` is replaced in one step; a directory holding anything
    else is refused, so a mistyped path cannot delete unrelated files.

    Args:
        path: checkpoint directory (its parent is created if needed).
        kind: model kind, e.g. ``"neural_network"``; checked by :func:`load_checkpoint`.
        config: JSON-serialisable config (``dataclasses.asdict`` of the model's config).
        tensors: named tensors; saved contiguous and detached.
        extra: JSON-serialisable metadata such as feature dims.

    Raises:
        TypeError: ``config`` or ``extra`` is not JSON-serialisable (nothing is written).
        CheckpointError: ``path`` exists and is not a checkpoint directory.
    """
    directory = Path(path)
    flat = {name: t.detach().contiguous().cpu().clone() for name, t in tensors.items()}
    header = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "config": config,
        "extra": extra or {},
        "tensors": {name: list(t.shape) for name, t in flat.items()},
    }
    json.dumps(header)  # fails before any file is written
    _require_replaceable(directory)
    temp = temporary_sibling(directory)
    try:
        tensors_path = temp / TENSORS_FILE
        save_file(flat, str(tensors_path))
        header["sha256"] = {TENSORS_FILE: _sha256(tensors_path)}
        _write_synced(tensors_path, None)
        _write_synced(temp / CONFIG_FILE, json.dumps(header, indent=2, sort_keys=True) + "\n")
        _fsync_directory(temp)
        replace_directory(temp, directory)
    finally:
        _remove(temp)
    return directory


def temporary_sibling(target: Path) -> Path:
    """A new empty directory ``.NAME.tmp-PID-XXXXXXXX`` beside ``target`` (parents created).

    Temporaries of ``target`` left by processes that no longer run are deleted first.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(target)
    temp = target.parent / f".{target.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
    temp.mkdir()
    return temp


def replace_directory(source: Path, target: Path) -> None:
    """Puts directory ``source`` at ``target`` in one atomic step and deletes the previous target.

    ``source`` must be a sibling of ``target`` (same filesystem), e.g. from
    :func:`temporary_sibling`. Readers see the old or the new directory, never a mix (where the
    filesystem lacks an atomic exchange, ``target`` is briefly missing while the old one is
    moved aside).
    """
    _swap_into_place(source, target)
    _remove(source)  # after the swap it holds the previous target
    _fsync_directory(target.parent)


def _require_replaceable(directory: Path) -> None:
    if directory.is_symlink() or not directory.exists():
        return
    if not directory.is_dir():
        raise CheckpointError(f"cannot save a checkpoint to {directory}: it is a file")
    ours = (CONFIG_FILE, TENSORS_FILE)
    foreign = sorted(p.name for p in directory.iterdir() if p.name not in ours)
    if foreign:
        raise CheckpointError(
            f"cannot save a checkpoint to {directory}: it is a directory holding "
            f"other files ({', '.join(foreign[:5])}); choose an empty or new "
            f"directory"
        )


def _swap_into_place(temp: Path, directory: Path) -> None:
    """Moves ``temp`` to ``directory``; an existing ``directory`` ends up at ``temp``."""
    for _ in range(100):  # another process may create or swap ``directory`` meanwhile
        if not (directory.exists() or directory.is_symlink()):
            try:
                if not _renameat2(temp, directory, _RENAME_NOREPLACE):
                    os.rename(temp, directory)  # no renameat2 here: a plain rename
                return
            except OSError as err:
                if err.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                continue
        try:
            if _renameat2(temp, directory, _RENAME_EXCHANGE):
                return
        except FileNotFoundError:
            continue
        # No atomic exchange on this platform or filesystem: move the old one aside, then in.
        aside = temp.with_name(temp.name + "-old")
        os.rename(directory, aside)
        os.rename(temp, directory)
        os.rename(aside, temp)
        return
    raise CheckpointError(f"could not move the new checkpoint into {directory}")


_LIBC = None


def _renameat2(source: Path, target: Path, flags: int) -> bool:
    """``renameat2(2)``; False where the platform or filesystem lacks it."""
    global _LIBC
    if _LIBC is None:
        _LIBC = ctypes.CDLL(None, use_errno=True)
    function = getattr(_LIBC, "renameat2", None)
    if function is None:
        return False
    at_fdcwd = -100
    result = function(at_fdcwd, os.fsencode(source), at_fdcwd, os.fsencode(target), flags)
    if result == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(target))


def _remove_stale_temporaries(directory: Path) -> None:
    """Deletes temporaries of ``directory`` left by saves whose process no longer runs.

    A previous checkpoint moved aside (``-old``, the fallback without an atomic exchange) by a
    save killed before the new one moved in is put back instead.
    """
    with contextlib.suppress(OSError):
        for entry in sorted(directory.parent.iterdir(), key=lambda e: not e.name.endswith("-old")):
            match = _TEMP.match(entry.name.removesuffix("-old"))
            if match and match["name"] == directory.name and not process_alive(int(match["pid"])):
                if entry.name.endswith("-old") and not (
                    directory.exists() or directory.is_symlink()
                ):
                    os.rename(entry, directory)
                else:
                    _remove(entry)


def process_alive(pid: int) -> bool:
    """Whether a process with id ``pid`` runs (on this machine)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.exists():
        shutil.rmtree(path)  # does not follow symlinks inside


def _write_synced(path: Path, text: str | None) -> None:
    """Writes ``text`` (or, for None, keeps the file's bytes) and flushes the file to disk."""
    flags = os.O_WRONLY | getattr(os, "O_NOFOLLOW", 0)
    if text is not None:
        flags |= os.O_CREAT | os.O_EXCL
    fd = os.open(path, flags, 0o644)
    try:
        if text is not None:
            os.write(fd, text.encode())
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_directory(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every platform can open a directory
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# --------------------------------------------------------------------------------------- loading
def read_header(path: str | Path, expected_kind: str | None = None) -> CheckpointHeader:
    """Validates a checkpoint's ``config.json``, checksum and tensor header; reads no tensor data.

    Raises:
        CheckpointError: missing files, invalid JSON, wrong field types, wrong kind, format version
            mismatch, a checksum mismatch (files of two different saves), a truncated or corrupt
            safetensors file, or tensors that disagree with the manifest.
    """
    directory = Path(path)
    if not directory.is_dir():
        raise CheckpointError(f"checkpoint directory {directory} does not exist")
    config_path, tensors_path = directory / CONFIG_FILE, directory / TENSORS_FILE
    for required in (config_path, tensors_path):
        if not required.is_file():
            raise CheckpointError(f"checkpoint {directory} is missing {required.name}")
    if config_path.stat().st_size > _MAX_CONFIG_BYTES:
        raise CheckpointError(
            f"{config_path} is {config_path.stat().st_size} bytes, more than "
            f"any config torch-it2pf writes ({_MAX_CONFIG_BYTES} at most)"
        )
    try:
        header = json.loads(config_path.read_text(), parse_constant=_refuse_constant)
    except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as err:
        raise CheckpointError(f"{config_path} is not valid JSON: {err}") from err
    except RecursionError as err:
        raise CheckpointError(f"{config_path} is nested too deeply to be a checkpoint") from err
    missing = {"format_version", "kind", "config", "extra", "tensors"} - set(
        header if isinstance(header, dict) else {}
    )
    if missing:
        raise CheckpointError(f"{config_path} lacks the field(s) {sorted(missing)}")
    version = header["format_version"]
    if type(version) is not int:
        raise CheckpointError(
            f"{config_path}: format_version is {version!r} "
            f"({type(version).__name__}), expected an integer"
        )
    if version not in _READABLE_VERSIONS:
        raise CheckpointError(
            f"{config_path} has format version {version}, this version of "
            f"torch-it2pf reads versions {list(_READABLE_VERSIONS)}"
        )
    for field, kind_of in (("kind", str), ("config", dict), ("extra", dict), ("tensors", dict)):
        if not isinstance(header[field], kind_of):
            raise CheckpointError(
                f"{config_path}: {field!r} is a {type(header[field]).__name__},"
                f" expected a {kind_of.__name__}"
            )
    if not isinstance(header["extra"].get("metadata", {}), dict):
        raise CheckpointError(f"{config_path}: extra.metadata is not a dict")
    manifest = _manifest(header["tensors"], config_path)
    kind = header["kind"]
    if expected_kind is not None and kind != expected_kind:
        raise CheckpointError(
            f"checkpoint {directory} holds a {kind!r} model, expected {expected_kind!r}"
        )
    if version >= 2:
        digests = header.get("sha256")
        expected_digest = digests.get(TENSORS_FILE) if isinstance(digests, dict) else None
        if not isinstance(expected_digest, str):
            raise CheckpointError(f"{config_path} lacks the checksum sha256.{TENSORS_FILE}")
        if _sha256(tensors_path) != expected_digest:
            raise CheckpointError(
                f"{tensors_path} does not match the checksum in {config_path}: "
                f"it is truncated or corrupt, or the two files come from "
                f"different saves"
            )
    try:
        with safe_open(str(tensors_path), framework="pt") as file:
            shapes = {name: tuple(file.get_slice(name).get_shape()) for name in file.keys()}
    except (SafetensorError, OSError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{tensors_path} is truncated or corrupt: {err}") from err
    check_tensor_shapes(shapes, manifest, directory)
    return CheckpointHeader(directory, kind, header["config"], header["extra"], shapes)


def _refuse_constant(name: str) -> None:
    raise ValueError(f"{name} is not a JSON number")


def _manifest(tensors: dict, where: Path) -> dict[str, tuple[int, ...]]:
    manifest = {}
    for name, shape in tensors.items():
        if not (isinstance(shape, list) and all(type(d) is int and d >= 0 for d in shape)):
            raise CheckpointError(
                f"{where}: the manifest's shape of {name!r} is {shape!r}, "
                f"expected a list of non-negative integers"
            )
        manifest[name] = tuple(shape)
    return manifest


def load_checkpoint(
    path: str | Path,
    expected_kind: str | None = None,
    *,
    build: Callable[[dict, dict], nn.Module] | None = None,
    infinite_ok: Iterable[str] | None = None,
) -> tuple[str, dict, dict[str, Tensor], dict]:
    """Reads a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: checkpoint directory.
        expected_kind: if given, the kind the checkpoint must have.
        build: if given, ``build(config, extra)`` constructs the unfitted module the checkpoint
            restores. It is run on fake tensors (no memory) and its state dict's shapes are
            compared with the tensor file's header before any tensor data is read, so dimensions
            edited in ``config.json`` cannot allocate more than the file holds.
        infinite_ok: names of the tensors that may hold +-inf; None (a reader that does not know
            the model) allows inf anywhere. NaN is refused everywhere.

    Returns:
        ``(kind, config, tensors, extra)``.

    Raises:
        CheckpointError: everything :func:`read_header` refuses, a config ``build`` rejects (any
            exception), tensors that do not match the module ``build`` makes, non-finite tensors.
    """
    header = read_header(path, expected_kind)
    if build is not None:
        check_tensor_shapes(header.shapes, _shapes_without_data(build, header), header.directory)
    tensors_path = header.directory / TENSORS_FILE
    try:
        tensors = load_file(str(tensors_path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{tensors_path} is truncated or corrupt: {err}") from err
    check_finite(tensors, header.directory, infinite_ok)
    return header.kind, header.config, tensors, header.extra


class _OnMeta(TorchFunctionMode):
    """Puts every tensor a torch function creates on the meta device, an explicit one included."""

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = dict(kwargs or {})
        if "device" in kwargs or func in _device_constructors():
            kwargs["device"] = "meta"
        return func(*args, **kwargs)


def _shapes_without_data(
    build: Callable[[dict, dict], nn.Module], header: CheckpointHeader
) -> dict[str, tuple[int, ...]]:
    """State-dict shapes of ``build(config, extra)``, built on the meta device or fake tensors."""
    from torch._subclasses.fake_tensor import FakeTensorMode

    # meta fails where a constructor reads a value (.item()); fake tensors fail where a module
    # is moved between devices or dtypes (skip_init, .to()): one of the two builds every model
    # we write (tests/test_reliability_checkpoint.py round-trips every kind and variant).
    errors = []
    for context in (_OnMeta, lambda: FakeTensorMode(allow_non_fake_inputs=True)):
        try:
            with context():
                return {
                    k: tuple(v.shape)
                    for k, v in build(header.config, header.extra).state_dict().items()
                }
        except Exception as err:  # any failure means the config is not one we wrote
            errors.append(err)
    # report the config's own error, not a limit of the meta device or of fake tensors
    real = [e for e in errors if not any(text in str(e) for text in _BUILD_MODE_LIMITS)]
    cause = real[0] if real else errors[-1]
    raise CheckpointError(
        f"checkpoint {header.directory} has an invalid config: {cause!r}"
    ) from cause


def restore_module(
    path: str | Path,
    kind: str,
    build: Callable[[dict, dict], nn.Module],
    infinite_ok: Iterable[str] = (),
) -> nn.Module:
    """A model's ``load``: checks the checkpoint against ``build`` (no memory), builds the model,
    loads its tensors and its metadata (through :func:`torch_it2pf.metadata.read_metadata`).

    Args:
        path: checkpoint directory.
        kind: the model kind it must hold.
        build: ``build(config, extra)``, the unfitted model of that config and extra.
        infinite_ok: tensors that may hold +-inf (e.g. a raw parameter at a closed end).

    Raises:
        CheckpointError: on anything :func:`load_checkpoint` refuses, a config ``build`` rejects,
            tensors of other shapes, or malformed metadata.
    """
    from torch_it2pf.metadata import read_metadata

    _, config, tensors, extra = load_checkpoint(
        path, expected_kind=kind, build=build, infinite_ok=infinite_ok
    )
    try:
        model = build(config, extra)
    except (TypeError, ValueError, KeyError, RuntimeError) as err:
        raise CheckpointError(f"checkpoint {path} has an invalid config: {err!r}") from err
    check_tensor_shapes(tensors, {k: tuple(v.shape) for k, v in model.state_dict().items()}, path)
    model.load_state_dict(tensors)
    metadata = dict(extra.get("metadata", {}))
    try:
        read_metadata(metadata)
    except ValueError as err:
        raise CheckpointError(f"checkpoint {path} has malformed metadata: {err}") from err
    model.metadata = metadata
    return model


def check_finite(
    tensors: dict[str, Tensor], where: object, infinite_ok: Iterable[str] | None = ()
) -> None:
    """Requires floating tensors to be finite; ``infinite_ok`` names (None: all) may be +-inf.

    Raises:
        CheckpointError: naming the tensors that hold NaN or inf.
    """
    allowed = set(tensors) if infinite_ok is None else set(infinite_ok)
    bad = []
    for name, t in tensors.items():
        if not (t.is_floating_point() or t.is_complex()):
            continue
        finite = bool(torch.isfinite(t).all())
        if not finite and (name not in allowed or bool(torch.isnan(t).any())):
            bad.append(name)
    if bad:
        raise CheckpointError(f"checkpoint {where}: tensor(s) {sorted(bad)} hold NaN or inf")


def check_tensor_shapes(
    tensors: dict[str, Tensor | tuple[int, ...]],
    expected: dict[str, tuple[int, ...]],
    where: object,
) -> None:
    """Requires ``tensors`` (tensors or shapes) to hold exactly the names in ``expected``.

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
        value = tensors[name]
        actual = tuple(value.shape) if isinstance(value, Tensor) else tuple(value)
        if actual != tuple(shape):
            raise CheckpointError(
                f"checkpoint {where}: tensor {name!r} has shape {actual}, expected {tuple(shape)}"
            )
