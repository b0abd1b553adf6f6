"""Checkpoints under hostile conditions: killed saves, planted symlinks, edited, corrupt files."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest
import torch

from torch_it2pf import GPIT2PFL, GPIT2PFLConfig, load_model, make_model
from torch_it2pf import _checkpoint as ckpt
from torch_it2pf._checkpoint import (
    CONFIG_FILE,
    TENSORS_FILE,
    CheckpointError,
    load_checkpoint,
    read_header,
    save_checkpoint,
)
from torch_it2pf.synthetic import make_coupled_limb_benchmark

# same names and shapes, so only the pairing of config and tensors tells them apart (on 5e49a68
# 14 of 40 kills left a mixed checkpoint that loaded, 16 an unloadable one)
OLD = ({"tag": "old"}, {"w": torch.full((200_000,), 1.0, dtype=torch.float64)})
NEW = ({"tag": "new"}, {"w": torch.full((200_000,), 2.0, dtype=torch.float64)})


def _is_exactly(path, state):
    _, config, tensors, _ = load_checkpoint(path)
    return (
        config == state[0]
        and tensors.keys() == state[1].keys()
        and all(torch.equal(tensors[k], v) for k, v in state[1].items())
    )


def _edit(path, change):
    header = json.loads((path / CONFIG_FILE).read_text())
    change(header)
    (path / CONFIG_FILE).write_text(json.dumps(header))


def test_kill9_during_saves_leaves_the_old_or_the_new_checkpoint(tmp_path):
    """SIGKILL a loop of alternating saves at random points: never a mixed or lost checkpoint."""
    target = tmp_path / "ckpt"
    save_checkpoint(target, "toy", *OLD)
    rng, seen = random.Random(16), set()
    for trial in range(40):
        if trial >= 10 and len(seen) == 2:
            break
        pid = os.fork()
        if pid == 0:  # child: save until killed
            try:
                while True:
                    for config, tensors in (NEW, OLD):
                        save_checkpoint(target, "toy", config, tensors)
            finally:
                os._exit(1)
        time.sleep(rng.uniform(0.002, 0.08 * (1 + trial // 10)))  # longer if saves are slow
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        survivor = "old" if _is_exactly(target, OLD) else "new"
        assert survivor == "old" or _is_exactly(target, NEW), f"mixed checkpoint on trial {trial}"
        seen.add(survivor)
    assert seen == {"old", "new"}  # the kills did land both before and after swaps
    save_checkpoint(target, "toy", *OLD)  # removes the temporaries of the killed processes
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"]


def test_normal_save_leaves_no_temporaries_and_replaces(tmp_path):
    target = tmp_path / "ckpt"
    save_checkpoint(target, "toy", *OLD)
    save_checkpoint(target, "toy", *NEW)
    assert _is_exactly(target, NEW)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"]
    assert sorted(p.name for p in target.iterdir()) == [CONFIG_FILE, TENSORS_FILE]


def test_save_without_atomic_exchange_still_replaces(tmp_path, monkeypatch):
    monkeypatch.setattr(ckpt, "_renameat2", lambda source, target, flags: False)
    target = tmp_path / "ckpt"
    save_checkpoint(target, "toy", *OLD)
    save_checkpoint(target, "toy", *NEW)
    assert _is_exactly(target, NEW)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"]


def test_a_checkpoint_moved_aside_by_a_killed_fallback_save_is_put_back(tmp_path, monkeypatch):
    """Without an atomic exchange, a save killed between its two renames leaves the old
    checkpoint at ``.NAME.tmp-PID-XXXXXXXX-old``; the next save restores it first."""
    target = tmp_path / "ckpt"
    save_checkpoint(target, "toy", *OLD)
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    temp = tmp_path / f".ckpt.tmp-{int(dead.stdout)}-0badcafe"
    target.rename(temp.with_name(temp.name + "-old"))
    temp.mkdir()
    (temp / TENSORS_FILE).write_bytes(b"half a file")

    def disk_full(tensors, filename):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ckpt, "save_file", disk_full)
    with pytest.raises(OSError, match="No space"):
        save_checkpoint(target, "toy", *NEW)
    assert _is_exactly(target, OLD)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"]


def test_failed_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    target = tmp_path / "ckpt"
    save_checkpoint(target, "toy", *OLD)

    def fail_half_way(tensors, filename):
        with open(filename, "wb") as file:
            file.write(b"\0" * 100)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ckpt, "save_file", fail_half_way)
    with pytest.raises(OSError, match="No space"):
        save_checkpoint(target, "toy", *NEW)
    assert _is_exactly(target, OLD)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"]


def test_save_does_not_follow_symlinks(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    target = tmp_path / "ckpt"
    save_checkpoint(target, "toy", *OLD)
    (target / CONFIG_FILE).unlink()
    (target / CONFIG_FILE).symlink_to(victim)
    save_checkpoint(target, "toy", *NEW)
    assert victim.read_text() == "precious"
    assert not (target / CONFIG_FILE).is_symlink() and _is_exactly(target, NEW)
    elsewhere = tmp_path / "elsewhere"
    save_checkpoint(elsewhere, "toy", *OLD)
    link = tmp_path / "link"
    link.symlink_to(elsewhere)
    save_checkpoint(link, "toy", *NEW)  # replaces the link, not the directory it points to
    assert _is_exactly(elsewhere, OLD) and _is_exactly(link, NEW) and not link.is_symlink()


def test_save_refuses_a_file_or_a_foreign_directory(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(CheckpointError, match="it is a file"):
        save_checkpoint(tmp_path / "file", "toy", *OLD)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "metrics.json").write_text("{}")
    with pytest.raises(CheckpointError, match=r"holding other files \(metrics.json\)"):
        save_checkpoint(tmp_path / "run", "toy", *OLD)
    assert (tmp_path / "run" / "metrics.json").exists()


def test_files_of_two_saves_are_refused(tmp_path):
    save_checkpoint(tmp_path / "a", "toy", *OLD)
    save_checkpoint(tmp_path / "b", "toy", *NEW)
    (tmp_path / "a" / TENSORS_FILE).write_bytes((tmp_path / "b" / TENSORS_FILE).read_bytes())
    with pytest.raises(CheckpointError, match="does not match the checksum"):
        load_checkpoint(tmp_path / "a")


def test_version_1_checkpoints_without_checksum_still_load(tmp_path):
    target = save_checkpoint(tmp_path / "c", "toy", *OLD)
    _edit(target, lambda h: (h.update(format_version=1), h.pop("sha256")))
    assert _is_exactly(target, OLD)
    _edit(target, lambda h: h.update(format_version=2))
    with pytest.raises(CheckpointError, match="lacks the checksum"):
        load_checkpoint(target)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda h: h.update(format_version=True), r"format_version is True \(bool\)"),
        (lambda h: h.update(format_version="2"), r"format_version is '2' \(str\)"),
        (lambda h: h.update(format_version=7), r"format version 7, .* reads versions \[1, 2\]"),
        (lambda h: h.update(tensors=[["w", [200000]]]), "'tensors' is a list, expected a dict"),
        (lambda h: h.update(config="x"), "'config' is a str, expected a dict"),
        (lambda h: h.update(kind=3), "'kind' is a int, expected a str"),
        (lambda h: h["extra"].update(metadata=[1]), "extra.metadata is not a dict"),
        (lambda h: h.update(tensors={"w": [-200000]}), "list of non-negative integers"),
        (lambda h: h.update(tensors={"w": [2e5]}), "list of non-negative integers"),
    ],
)
def test_edited_headers_raise_checkpoint_error(tmp_path, change, message):
    target = save_checkpoint(tmp_path / "c", "toy", *OLD)
    _edit(target, change)
    with pytest.raises(CheckpointError, match=message):
        read_header(target)


def test_deeply_nested_or_non_standard_json_raises_checkpoint_error(tmp_path):
    target = save_checkpoint(tmp_path / "c", "toy", *OLD)
    (target / CONFIG_FILE).write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(CheckpointError, match="nested too deeply"):
        read_header(target)
    (target / CONFIG_FILE).write_text('{"format_version": NaN}')
    with pytest.raises(CheckpointError, match="not valid JSON"):
        read_header(target)


def test_oversized_config_is_refused_before_reading(tmp_path):
    target = save_checkpoint(tmp_path / "c", "toy", *OLD)
    with open(target / CONFIG_FILE, "ab") as file:
        file.truncate(ckpt._MAX_CONFIG_BYTES + 1)  # sparse: no disk or memory used
    with pytest.raises(CheckpointError, match="more than any config torch-it2pf writes"):
        read_header(target)


def test_non_finite_tensors_are_refused_unless_named(tmp_path):
    w = torch.ones(4, dtype=torch.float64)
    w[2] = float("nan")
    with pytest.raises(CheckpointError, match=r"\['w'\] hold NaN or inf"):
        load_checkpoint(save_checkpoint(tmp_path / "nan", "toy", {}, {"w": w}))
    w[2] = float("inf")
    target = save_checkpoint(tmp_path / "inf", "toy", {}, {"w": w, "v": w.clone()})
    with pytest.raises(CheckpointError, match=r"\['v'\] hold NaN or inf"):
        load_checkpoint(target, infinite_ok=("w",))
    assert load_checkpoint(target)[2]["w"][2] == float("inf")  # a reader not knowing the model


SMALL_GP = {"n_rules": 3, "gp_observations": 16, "gp_iterations": 2}


@pytest.mark.parametrize(
    ("name", "config"),
    [
        ("gp_it2pfl", {}),
        ("gp_it2pfl", {"type_reducer": "soft", "temperature": 0.05}),
        ("gp_it2pfl", {"dtype": "float32"}),
        ("gp_it2pfl", {"rls_mode": "global"}),
        ("gp_it2pfl", {"derivatives": "offline", "type_reducer": "ekm"}),
        ("type1_pfl", {}),
        ("it2pfl_no_cross", {}),
        ("linear_tsk", {}),
        ("neural_network", {"max_epochs": 3, "progress": False}),
        ("gp_regression", {"max_train_points": 50, "training_iterations": 2, "progress": False}),
    ],
)
def test_every_model_kind_and_variant_round_trips(tmp_path, name, config):
    """The header check builds each model without data; that build must work for all of them."""
    torch.manual_seed(0)
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=200, seed=2)
    fuzzy = name not in ("neural_network", "gp_regression")
    model = make_model(name, **({**SMALL_GP, **config} if fuzzy else config))
    model.fit(data.x, data.y, data.dt, data.episode_index)
    loaded = load_model(model.save(tmp_path / name))
    assert type(loaded) is type(model)
    for key, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    torch.testing.assert_close(
        loaded.predict(data.x[:50], data.dt), model.predict(data.x[:50], data.dt), rtol=0, atol=0
    )


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    torch.manual_seed(0)
    data = make_coupled_limb_benchmark(seed=0)
    n = 800
    models = {
        "gp_it2pfl": GPIT2PFL(GPIT2PFLConfig(n_rules=3)),
        "neural_network": make_model("neural_network", max_epochs=5),
    }
    root = tmp_path_factory.mktemp("fitted")
    return {
        name: model.fit(data.x[:n], data.y[:n], data.dt, data.episode_index[:n]).save(root / name)
        for name, model in models.items()
    }


@pytest.mark.parametrize(
    ("name", "section", "key", "value", "message"),
    [
        ("gp_it2pfl", "extra", "n_rules", -1, "negative dimension"),
        ("gp_it2pfl", "extra", "n_observations", 10**6, r"'membership.train_x' has shape"),
        ("gp_it2pfl", "extra", "n_observations", 4000, r"'membership.train_x' has shape"),
        ("gp_it2pfl", "extra", "n_inputs", "three", "invalid literal"),
        ("gp_it2pfl", "extra", "dt", None, "invalid config"),
        (
            "neural_network",
            "config",
            "hidden_sizes",
            [10**7, 10**7],
            r"'network.0.weight' has shape",
        ),
        ("neural_network", "config", "hidden_sizes", [-1, 3], "invalid config"),
        ("neural_network", "extra", "n_outputs", 10**9, "has shape"),
    ],
)
def test_edited_dimensions_raise_before_allocating(
    fitted, tmp_path, name, section, key, value, message
):
    """A claimed dimension is checked against the tensor file's header; nothing is allocated."""
    target = tmp_path / "c"
    target.mkdir()
    for file in (CONFIG_FILE, TENSORS_FILE):
        (target / file).write_bytes((fitted[name] / file).read_bytes())
    _edit(target, lambda h: h[section].update({key: value}))
    with pytest.raises(CheckpointError, match=message):
        load_model(target)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("alpha", -1.0, r"invalid config: ValueError\('alpha must be > 0, got -1.0'\)"),
        ("type_reducer", "bogus", r"invalid config: ValueError\(\"type_reducer must be one of"),
        (
            "temperature",
            -1,
            r"invalid config: ValueError\(\"temperature is only used by "
            r"method='soft'",
        ),
        ("n_rules", "8", r"invalid config: TypeError"),
    ],
)
def test_edited_config_values_report_the_configs_own_error(fitted, tmp_path, key, value, message):
    """Not a limit of the data-free build (``.item()`` on meta tensors) but what is wrong."""
    target = tmp_path / "c"
    target.mkdir()
    for file in (CONFIG_FILE, TENSORS_FILE):
        (target / file).write_bytes((fitted["gp_it2pfl"] / file).read_bytes())
    _edit(target, lambda h: h["config"].update({key: value}))
    with pytest.raises(CheckpointError, match=message) as info:
        load_model(target)
    assert "meta tensors" not in str(info.value) and "swap" not in str(info.value)


def test_nan_consequents_are_refused_at_load(fitted, tmp_path):
    _, config, tensors, extra = load_checkpoint(fitted["gp_it2pfl"])
    tensors["rls.H"][0, 0, 0] = float("nan")
    target = save_checkpoint(tmp_path / "c", "gp_it2pfl", config, tensors, extra)
    with pytest.raises(CheckpointError, match=r"\['rls.H'\] hold NaN"):
        load_model(target)
