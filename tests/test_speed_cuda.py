"""The inference core, the exported predictor and the GP membership fit on a CUDA device equal
their CPU results (skipped without CUDA)."""

import copy

import pytest
import torch

from torch_it2pf import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.export import build_predictor
from torch_it2pf.export.verify import probe_inputs
from torch_it2pf.membership import GPMembership
from torch_it2pf.models.inference import low_rank_inference
from torch_it2pf.synthetic import make_coupled_limb_benchmark

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


@pytest.fixture(scope="module")
def fitted():
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=300, seed=1)
    config = GPIT2PFLConfig(n_rules=4, gp_observations=64, gp_iterations=10)
    return data, GPIT2PFL(config).fit(data.x, data.y, data.dt, data.episode_index)


def test_exported_predictor_on_cuda_equals_cpu(fitted):
    """Exact and low-rank exports: forward and streaming steps on the GPU against the CPU."""
    data, model = fitted
    x = probe_inputs(model, batch=2, steps=60, seed=2)
    exact, compressed = build_predictor(model), build_predictor(model)
    low_rank_inference(compressed.core, model.features(data.x, data.dt, data.episode_index)[0])
    for module in (exact, compressed):
        cpu = torch.jit.script(copy.deepcopy(module))
        gpu = torch.jit.script(copy.deepcopy(module).to("cuda"))
        reference = cpu.forward_details(x)
        out = gpu.forward_details(x.cuda())
        for a, b in zip(out, reference, strict=True):
            torch.testing.assert_close(a.cpu(), b, rtol=0, atol=1e-10)
        state, steps = gpu.init_state(2), []
        for t in range(x.shape[1]):
            y_t, state = gpu.step(x[:, t].cuda(), state)
            steps.append(y_t.cpu())
        torch.testing.assert_close(torch.stack(steps, 1), reference[0], rtol=0, atol=1e-10)


def test_gp_membership_fit_on_cuda_equals_cpu(fitted):
    data, model = fitted
    z = model.features(data.x, data.dt, data.episode_index)[0]
    zm = model.input_scaler.transform(data.x)
    centers, chi = model.membership.centers, float(model.membership.chi.detach())
    for optimizer in ("adam", "lbfgs"):
        cpu = GPMembership(centers, chi).fit(
            z, zm, n_observations=64, n_iter=20, optimizer=optimizer
        )
        gpu = (
            GPMembership(centers.cuda(), chi)
            .to("cuda")
            .fit(z.cuda(), zm.cuda(), n_observations=64, n_iter=20, optimizer=optimizer)
        )
        with torch.no_grad():
            torch.testing.assert_close(gpu.lengthscale.cpu(), cpu.lengthscale, rtol=1e-7, atol=0)
            torch.testing.assert_close(gpu.outputscale.cpu(), cpu.outputscale, rtol=1e-7, atol=0)
