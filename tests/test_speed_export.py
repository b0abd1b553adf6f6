"""The torch.export program of the streaming step equals the TorchScript predictor's step
(exact and low-rank), saved and loaded back; its AOTInductor package equals the program."""

import shutil

import pytest
import torch

from torch_it2pf import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.export import build_predictor
from torch_it2pf.export.exported_program import compile_package, export_program, load_package
from torch_it2pf.export.verify import probe_inputs
from torch_it2pf.models.inference import low_rank_inference
from torch_it2pf.synthetic import make_coupled_limb_benchmark


@pytest.fixture(scope="module")
def fitted():
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=300, seed=2)
    model = GPIT2PFL(GPIT2PFLConfig(n_rules=4, gp_observations=64, gp_iterations=10))
    return data, model.fit(data.x, data.y, data.dt, data.episode_index)


@pytest.mark.parametrize("low_rank", [False, True])
def test_exported_program_step_equals_torchscript_step(fitted, low_rank, tmp_path):
    data, model = fitted
    probes = model.features(data.x, data.dt, data.episode_index)[0] if low_rank else None
    path = tmp_path / "step.pt2"
    export_program(model, path, batch=2, low_rank=low_rank, probes=probes)
    program = torch.export.load(str(path)).module()
    predictor = build_predictor(model)
    if low_rank:
        low_rank_inference(predictor.core, probes)
    scripted = torch.jit.script(predictor)
    x = probe_inputs(model, batch=2, steps=40, seed=3)
    state = scripted.init_state(2)
    mean, cov, started = state
    for t in range(x.shape[1]):
        *expected, state = scripted.step_details(x[:, t], state)
        *got, mean, cov = program(x[:, t], mean, cov, started)
        started = torch.ones_like(started)
        for a, b in zip(got, expected, strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-13)
        torch.testing.assert_close(mean, state[0], rtol=0, atol=1e-13)


def test_export_program_rejects_a_bad_batch(fitted):
    with pytest.raises(ValueError, match="batch must be >= 1"):
        export_program(fitted[1], batch=0)


@pytest.mark.skipif(
    shutil.which("c++") is None and shutil.which("g++") is None,
    reason="AOTInductor needs a C++ compiler",
)
def test_aot_inductor_package_equals_the_program(fitted, tmp_path):
    data, model = fitted
    program = export_program(model, batch=1)
    step = load_package(compile_package(program, tmp_path / "step.pt2"))
    reference = program.module()
    x = probe_inputs(model, batch=1, steps=20, seed=4)
    mean, cov, started = model.inference().init_state(1)
    state = (mean, cov)
    for t in range(x.shape[1]):
        got = step(x[:, t], *state, started)
        expected = reference(x[:, t], *state, started)
        for a, b in zip(got, expected, strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-12)
        state, started = (expected[5], expected[6]), torch.ones_like(started)
