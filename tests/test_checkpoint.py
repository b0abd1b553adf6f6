"""Checkpoint directory format: round trip and every failure mode raising CheckpointError."""

import json

import pytest
import torch

from torch_it2pf._checkpoint import (
    CONFIG_FILE,
    FORMAT_VERSION,
    TENSORS_FILE,
    CheckpointError,
    check_tensor_shapes,
    load_checkpoint,
    save_checkpoint,
)

TENSORS = {
    "weight": torch.arange(12, dtype=torch.float64).reshape(3, 4),
    "count": torch.tensor([1, 2, 3], dtype=torch.int64),
}


@pytest.fixture()
def checkpoint(tmp_path):
    return save_checkpoint(
        tmp_path / "ckpt", "toy", {"a": 1, "b": [0.5, 2.0]}, TENSORS, {"n_inputs": 3}
    )


def _edit_header(path, **changes):
    header = json.loads((path / CONFIG_FILE).read_text())
    header.update(changes)
    (path / CONFIG_FILE).write_text(json.dumps(header))


def test_round_trip(checkpoint):
    kind, config, tensors, extra = load_checkpoint(checkpoint, expected_kind="toy")
    assert (kind, config, extra) == ("toy", {"a": 1, "b": [0.5, 2.0]}, {"n_inputs": 3})
    assert set(tensors) == set(TENSORS)
    for name, value in TENSORS.items():
        assert tensors[name].dtype == value.dtype
        assert torch.equal(tensors[name], value)
    header = json.loads((checkpoint / CONFIG_FILE).read_text())
    assert header["format_version"] == FORMAT_VERSION
    assert header["tensors"] == {"weight": [3, 4], "count": [3]}


def test_non_contiguous_tensor_is_saved(tmp_path):
    t = torch.arange(6.0).reshape(2, 3).T
    _, _, tensors, _ = load_checkpoint(save_checkpoint(tmp_path, "toy", {}, {"t": t}))
    assert torch.equal(tensors["t"], t)


def test_unserialisable_config_writes_nothing(tmp_path):
    with pytest.raises(TypeError):
        save_checkpoint(tmp_path / "c", "toy", {"f": object()}, TENSORS)
    assert not (tmp_path / "c" / TENSORS_FILE).exists()


def test_missing_directory(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nowhere")


@pytest.mark.parametrize("name", [CONFIG_FILE, TENSORS_FILE])
def test_missing_file(checkpoint, name):
    (checkpoint / name).unlink()
    with pytest.raises(CheckpointError, match=f"missing {name}"):
        load_checkpoint(checkpoint)


@pytest.mark.parametrize("keep", [0, 7, 60, -9])
def test_truncated_safetensors(checkpoint, keep):
    data = (checkpoint / TENSORS_FILE).read_bytes()
    (checkpoint / TENSORS_FILE).write_bytes(data[:keep])  # negative: drop the last bytes
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(checkpoint)


def test_garbage_safetensors(checkpoint):
    (checkpoint / TENSORS_FILE).write_bytes(b"not a tensor file" * 10)
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(checkpoint)


def test_corrupt_json(checkpoint):
    text = (checkpoint / CONFIG_FILE).read_text()
    (checkpoint / CONFIG_FILE).write_text(text[: len(text) // 2])
    with pytest.raises(CheckpointError, match="not valid JSON"):
        load_checkpoint(checkpoint)


def test_json_lacking_fields(checkpoint):
    (checkpoint / CONFIG_FILE).write_text(json.dumps({"kind": "toy"}))
    with pytest.raises(CheckpointError, match="lacks the field"):
        load_checkpoint(checkpoint)
    (checkpoint / CONFIG_FILE).write_text("[1, 2]")
    with pytest.raises(CheckpointError, match="lacks the field"):
        load_checkpoint(checkpoint)


def test_wrong_kind(checkpoint):
    with pytest.raises(CheckpointError, match="holds a 'toy' model, expected 'other'"):
        load_checkpoint(checkpoint, expected_kind="other")


def test_format_version_mismatch(checkpoint):
    _edit_header(checkpoint, format_version=FORMAT_VERSION + 1)
    with pytest.raises(CheckpointError, match="format version"):
        load_checkpoint(checkpoint)


def test_manifest_mismatch_is_caught(checkpoint):
    header = json.loads((checkpoint / CONFIG_FILE).read_text())
    _edit_header(checkpoint, tensors={**header["tensors"], "bias": [4]})
    with pytest.raises(CheckpointError, match=r"missing tensor\(s\) \['bias'\]"):
        load_checkpoint(checkpoint)
    _edit_header(checkpoint, tensors={"weight": [4, 3], "count": [3]})
    with pytest.raises(CheckpointError, match="'weight' has shape"):
        load_checkpoint(checkpoint)


def test_check_tensor_shapes_messages():
    with pytest.raises(CheckpointError, match=r"missing tensor\(s\) \['alpha'\]"):
        check_tensor_shapes(TENSORS, {"weight": (3, 4), "count": (3,), "alpha": (2,)}, "here")
    with pytest.raises(CheckpointError, match=r"unexpected tensor\(s\) \['count'\]"):
        check_tensor_shapes(TENSORS, {"weight": (3, 4)}, "here")
    with pytest.raises(CheckpointError, match=r"expected \(4, 3\)"):
        check_tensor_shapes(TENSORS, {"weight": (4, 3), "count": (3,)}, "here")
    check_tensor_shapes(TENSORS, {"weight": (3, 4), "count": (3,)}, "here")


def test_checkpoint_error_is_value_error():
    assert issubclass(CheckpointError, ValueError)
