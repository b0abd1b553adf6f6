"""The inference core's row path (models/inference.py): blocks, outputs split after them.

``_rows`` rescales and splits its outputs after the blocks, so that the streaming ``step`` of a
scripted predictor (which needs only ``y``) runs none of the others; these tests hold the split
outputs to the one-block ones, eager and scripted, for GP and type-1 memberships, with the
fallback on, and the exported ``step`` to ``step_details``.
"""

import copy

import pytest
import torch

from torch_it2pf.export import build_predictor
from torch_it2pf.export.verify import probe_inputs
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.synthetic import make_coupled_limb_benchmark


@pytest.fixture(scope="module")
def fitted():
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=400, seed=3)
    models = {}
    for name, overrides in (
        ("gp", {}),
        ("type1", {"membership": "type1"}),
        ("fallback", {"fallback_quantile": 0.5}),
    ):
        config = GPIT2PFLConfig(gp_observations=48, gp_iterations=5, **overrides)
        models[name] = GPIT2PFL(config).fit(data.x, data.y, data.dt, data.episode_index)
    return models


@pytest.mark.parametrize("name", ["gp", "type1", "fallback"])
def test_rows_in_blocks_equal_one_block(fitted, name):
    model = fitted[name]
    x = probe_inputs(model, batch=3, steps=50, seed=4)
    core = model.inference()
    kin = core.filter_sequences(x)
    whole = core(*kin)
    blocked = copy.deepcopy(core)
    blocked.block_rows = 7  # 150 rows in 22 blocks, the last one short
    scripted = torch.jit.script(blocked)
    with torch.no_grad():
        for out in (blocked(*kin), scripted(*kin)):
            assert len(out) == len(whole)
            for got, want in zip(out, whole, strict=True):
                assert got.shape == want.shape
                torch.testing.assert_close(got, want, rtol=0, atol=1e-12)
    y, y_l, y_r, lower, upper, rules = whole
    assert y.shape == (150, model.n_outputs) and lower.shape == (150, model.n_rules)
    assert rules.shape == (150, model.n_outputs, model.n_rules)
    torch.testing.assert_close(y, 0.5 * (y_l + y_r), rtol=0, atol=1e-12)
    assert bool((lower <= upper).all()) and bool((y_l <= y_r + 1e-12).all())


@pytest.mark.parametrize("name", ["gp", "fallback"])
def test_exported_step_equals_step_details_and_forward(fitted, name):
    model = fitted[name]
    module = torch.jit.script(build_predictor(model))
    x = probe_inputs(model, batch=2, steps=30, seed=5)
    state, details_state = module.init_state(2), module.init_state(2)
    steps = []
    for t in range(x.shape[1]):
        y_t, state = module.step(x[:, t], state)
        details = module.step_details(x[:, t], details_state)
        details_state = details[5]
        assert torch.equal(y_t, details[0])
        steps.append(y_t)
    torch.testing.assert_close(torch.stack(steps, 1), module(x), rtol=0, atol=1e-12)
