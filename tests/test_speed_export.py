"""The torch.export program of the streaming step equals the TorchScript predictor's step
(exact and low-rank), saved and loaded back with its metadata; its AOTInductor package, written
by ``it2pf-export --format aoti``, equals the program."""

import json
import shutil

import pytest
import torch

from torch_it2pf import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.cli.export import main as export_main
from torch_it2pf.export import build_predictor, export_model
from torch_it2pf.export.exported_program import (
    METADATA_KEY,
    export_program,
    load_package,
    load_program,
)
from torch_it2pf.export.verify import check_step_parity, probe_inputs
from torch_it2pf.models.inference import low_rank_inference
from torch_it2pf.registry import make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark

NAMES = {"input_names": ["hx", "hy", "hz"], "output_names": ["fx", "fy", "fz"]}


@pytest.fixture(scope="module")
def fitted():
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=300, seed=2)
    model = GPIT2PFL(GPIT2PFLConfig(n_rules=4, gp_observations=64, gp_iterations=10))
    model.fit(data.x, data.y, data.dt, data.episode_index)
    model.metadata.update(NAMES)
    return data, model


@pytest.fixture(scope="module")
def checkpoint(fitted, tmp_path_factory):
    path = tmp_path_factory.mktemp("export") / "checkpoint"
    fitted[1].save(path)
    return path


@pytest.mark.parametrize("low_rank", [False, True])
def test_exported_program_step_equals_torchscript_step(fitted, low_rank, tmp_path):
    data, model = fitted
    probes = model.features(data.x, data.dt, data.episode_index)[0] if low_rank else None
    path = tmp_path / "step.pt2"
    export_program(model, path, batch=2, low_rank=low_rank, probes=probes)
    program = load_program(path)
    predictor = build_predictor(model)
    if low_rank:
        low_rank_inference(predictor.core, probes)
    scripted = torch.jit.script(predictor)
    x = probe_inputs(model, batch=2, steps=40, seed=3)
    state, loaded_state = scripted.init_state(2), program.init_state(2)
    for t in range(x.shape[1]):
        *expected, state = scripted.step_details(x[:, t], state)
        *got, loaded_state = program.step_details(x[:, t], loaded_state)
        for a, b in zip(got, expected, strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-13)
        torch.testing.assert_close(loaded_state[0], state[0], rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="batch 2 .static., not 1"):
        program.init_state(1)


def test_program_metadata_is_the_torchscript_exports_in_strict_json(fitted, tmp_path):
    _, model = fitted
    scripted = export_model(model, tmp_path / "model.pt", low_rank=False)
    export_program(model, tmp_path / "step.pt2", low_rank=False)
    meta = load_program(tmp_path / "step.pt2").metadata
    for name in ("model_name", "input_names", "output_names", "fps", "dtype_name", "n_inputs"):
        assert meta[name] == getattr(scripted, name), name
    assert meta["input_names"] == NAMES["input_names"]
    assert meta["dt"] == model.dt and meta["batch"] == 1 and meta["n_rules"] == 4
    assert meta["gp_variance"] == "exact"
    assert meta["workspace_lower"] == [None] * 3  # unknown bounds: null, not Infinity
    assert meta["source"]["config"]["n_rules"] == 4

    def no_constants(name):
        raise AssertionError(f"{name} is not JSON")

    json.loads(json.dumps(meta, allow_nan=False), parse_constant=no_constants)


def test_export_program_rejects_a_bad_batch(fitted):
    with pytest.raises(ValueError, match="batch must be >= 1"):
        export_program(fitted[1], batch=0)


def test_cli_program_format_and_its_errors(fitted, checkpoint, tmp_path, capsys):
    data, _ = fitted
    out = tmp_path / "step.pt2"
    assert export_main([str(checkpoint), str(out), "--format", "program", "--batch", "3"]) == 0
    printed = capsys.readouterr().out
    assert "a step of 3 stream(s) (static)" in printed and "max |diff| step" in printed
    assert load_program(out).metadata["batch"] == 3
    network = make_model("neural_network", max_epochs=1, progress=False)
    network.fit(data.x, data.y, data.dt, data.episode_index).save(tmp_path / "network")
    cases = [
        ([str(tmp_path / "network"), str(tmp_path / "n.pt2"), "--format", "program"], "only"),
        ([str(checkpoint), str(tmp_path / "a.pt"), "--format", "aoti"], ".pt2 file"),
        ([str(checkpoint), str(tmp_path / "f.pt2"), "--format", "program", "--freeze"], "freeze"),
        ([str(checkpoint), str(tmp_path / "b.pt"), "--batch", "2"], "--batch applies"),
        ([str(checkpoint), str(tmp_path / "c.pt"), "--format", "onnx"], "--format must be"),
    ]
    for argv, message in cases:
        assert export_main(argv) == 2, argv
        assert message in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["network", "step.pt2"]


@pytest.mark.skipif(
    shutil.which("c++") is None and shutil.which("g++") is None,
    reason="AOTInductor needs a C++ compiler",
)
def test_aot_inductor_package_from_the_cli_equals_the_program(fitted, checkpoint, tmp_path):
    _, model = fitted
    path = tmp_path / "step.pt2"
    assert export_main([str(checkpoint), str(path), "--format", "aoti"]) == 0
    package = load_package(path)
    assert package.metadata["input_names"] == NAMES["input_names"]
    assert METADATA_KEY in torch._inductor.aoti_load_package(str(path)).get_metadata()
    export_program(model, tmp_path / "program.pt2")
    program = load_program(tmp_path / "program.pt2")
    x = probe_inputs(model, batch=1, steps=20, seed=4)
    state = package.init_state(1)
    for t in range(x.shape[1]):
        got = package.step_details(x[:, t], state)
        expected = program.step_details(x[:, t], state)
        for a, b in zip(got[:5], expected[:5], strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-12)
        state = expected[5]


def test_a_type1_ablation_exports_its_step(fitted, tmp_path):
    data, _ = fitted
    model = make_model("type1_pfl", n_rules=4).fit(data.x, data.y, data.dt, data.episode_index)
    export_program(model, tmp_path / "type1.pt2")
    step = load_program(tmp_path / "type1.pt2")
    assert step.metadata["gp_variance"] == "none (type-1 memberships)"
    x = probe_inputs(model, batch=1, steps=30, seed=5)
    assert check_step_parity(model, step, x)["step"] < 1e-12
    with pytest.raises(ValueError, match="low_rank applies to GP-IT2PFL"):
        export_program(model, low_rank=True)


@pytest.mark.parametrize(
    "options",
    [{"type_reducer": "soft", "temperature": 0.1}, {"n_rules": 10}],
    ids=["soft reducer (a tuned model)", "more rules than vertex enumeration takes"],
)
def test_the_sort_based_reducers_export_too(fitted, options, tmp_path):
    data, _ = fitted
    config = GPIT2PFLConfig(gp_observations=64, gp_iterations=10, **options)
    model = GPIT2PFL(config).fit(data.x, data.y, data.dt, data.episode_index)
    export_program(model, tmp_path / "step.pt2", batch=2)
    x = probe_inputs(model, batch=2, steps=30, seed=6)
    assert check_step_parity(model, load_program(tmp_path / "step.pt2"), x)["step"] < 1e-12


def test_an_iterative_reducer_is_refused_with_its_name(fitted):
    data, _ = fitted
    config = GPIT2PFLConfig(gp_observations=64, gp_iterations=10, type_reducer="km")
    model = GPIT2PFL(config).fit(data.x, data.y, data.dt, data.episode_index)
    with pytest.raises(ValueError, match="this model uses 'km': export it as TorchScript"):
        export_program(model)
