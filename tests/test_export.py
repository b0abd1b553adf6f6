"""TorchScript export: parity with the eager models in a fresh torch-only process, metadata, input
errors, the fast membership and type-reduction paths against the library, the CLI."""

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from torch_it2pf.cli.export import main as export_main
from torch_it2pf.export import build_predictor, export_model
from torch_it2pf.export.verify import eager_forward, probe_inputs
from torch_it2pf.membership.cached_posterior import CachedGPPosterior
from torch_it2pf.models import GPIT2PFL
from torch_it2pf.models._vertex_reduction import reduce_vertices, vertex_matrix
from torch_it2pf.polynomial import polynomial_operator_core, polynomial_regressor_core
from torch_it2pf.registry import MODEL_NAMES, make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark
from torch_it2pf.type_reduction import karnik_mendel

DATASET = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"
FUZZY = ("gp_it2pfl", "type1_pfl", "it2pfl_no_cross", "linear_tsk")
OVERRIDES = {
    **{name: {"gp_observations": 64, "gp_iterations": 15} for name in FUZZY},
    "neural_network": {"max_epochs": 8, "features": "kinematic", "progress": False},
    "gp_regression": {"max_train_points": 200, "training_iterations": 10, "progress": False},
}


def _recorded():
    """Two training episodes and one held-out episode: the shipped ball dataset if present."""
    parquet = DATASET / "data" / "chunk-000" / "file-000.parquet"
    if not parquet.exists():
        data = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=400, seed=3)
        train, test = data.split(test_episodes=[2])
        meta = {"fps": 1.0 / data.dt}
        return train.x, train.y, train.episode_index, test.x, meta
    import pyarrow.parquet as pq

    table = pq.read_table(
        parquet, columns=["observation.leader_ee", "observation.follower_ee", "episode_index"]
    )
    x = np.stack(table.column("observation.leader_ee").to_numpy(zero_copy_only=False))
    y = np.stack(table.column("observation.follower_ee").to_numpy(zero_copy_only=False))
    episode = table.column("episode_index").to_numpy()
    info = json.loads((DATASET / "meta" / "info.json").read_text())["features"]
    train = episode <= 1
    meta = {
        "input_features": "observation.leader_ee",
        "output_features": "observation.follower_ee",
        "input_names": info["observation.leader_ee"]["names"],
        "output_names": info["observation.follower_ee"]["names"],
        "fps": 100,
        "workspace_bounds": {"lower": y[train].min(0).tolist(), "upper": y[train].max(0).tolist()},
    }
    return (
        _f64(x[train]),
        _f64(y[train]),
        torch.as_tensor(episode[train]),
        _f64(x[episode == 2]),
        meta,
    )


def _f64(array: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(array, dtype=torch.float64)


@pytest.fixture(scope="module")
def recorded():
    return _recorded()


@pytest.fixture(scope="module")
def models(recorded):
    x, y, episodes, _, meta = recorded
    fitted = {}
    for name in MODEL_NAMES:
        model = make_model(name, **OVERRIDES[name]).fit(x, y, 0.01, episodes)
        model.metadata = dict(meta)
        fitted[name] = model
    return fitted


@pytest.fixture(scope="module")
def exported(models, recorded, tmp_path_factory):
    """Every model exported, with probe inputs and the eager references saved beside them."""
    folder = tmp_path_factory.mktemp("exported")
    held_out = recorded[3]
    probe = torch.stack([held_out[:300], held_out[300:600]])  # two recorded sequences
    reference = {"x": probe}
    for name, model in models.items():
        export_model(model, folder / f"{name}.pt")
        reference[f"{name}.y"] = eager_forward(model, probe)
        if isinstance(model, GPIT2PFL):
            details = [model.predict(seq, 0.01, causal=True, details=True) for seq in probe]
            for field in ("y_lower", "y_upper", "firing_lower", "firing_upper"):
                reference[f"{name}.{field}"] = torch.stack([getattr(d, field) for d in details])
    torch.save(reference, folder / "reference.pt")
    return folder


FRESH_PROCESS = textwrap.dedent("""
    import importlib.abc, json, sys
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] == "torch_it2pf":
                raise ImportError("torch_it2pf must not be needed to run an export")
    sys.meta_path.insert(0, Block())
    import torch
    folder, names, fuzzy = sys.argv[1], sys.argv[2].split(","), sys.argv[3].split(",")
    ref = torch.load(folder + "/reference.pt", weights_only=True)
    x, out = ref["x"], {}
    for name in names:
        module = torch.jit.load(f"{folder}/{name}.pt")
        err = lambda a, key: float((a - ref[f"{name}.{key}"]).abs().max())
        state, steps, details = module.init_state(x.shape[0]), [], []
        for t in range(x.shape[1]):
            if name in fuzzy:
                *d, state = module.step_details(x[:, t], state)
                details.append(d)
            else:
                y_t, state = module.step(x[:, t], state)
                steps.append(y_t)
        out[name] = {"forward": err(module(x), "y")}
        if name in fuzzy:
            stacked = [torch.stack([d[k] for d in details], 1) for k in range(5)]
            batch = module.forward_details(x)
            keys = ["y", "y_lower", "y_upper", "firing_lower", "firing_upper"]
            for k, key in enumerate(keys):
                out[name]["step." + key] = err(stacked[k], key)
                out[name]["forward." + key] = err(batch[k], key)
        else:
            out[name]["step"] = err(torch.stack(steps, 1), "y")
    assert "torch_it2pf" not in sys.modules
    try:  # the guard is live: nothing above could have imported the package unnoticed
        import torch_it2pf  # noqa: F401
    except ImportError as err:
        out["guard"] = str(err)
    print(json.dumps(out))
""")


def test_exports_reproduce_eager_predictions_in_a_torch_only_process(exported):
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            FRESH_PROCESS,
            str(exported),
            ",".join(MODEL_NAMES),
            ",".join(FUZZY),
        ],
        capture_output=True,
        text=True,
        cwd=exported,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    deviations = json.loads(result.stdout)
    assert deviations.pop("guard") == "torch_it2pf must not be needed to run an export"
    assert set(deviations) == set(MODEL_NAMES)
    for name, errors in deviations.items():
        assert len(errors) == (11 if name in FUZZY else 2)
        for key, error in errors.items():
            assert error <= 1e-13, f"{name} {key}: {error}"  # float64: measured <= 7e-16


def test_metadata_attributes(models, exported, recorded):
    meta = recorded[4]
    for name, model in models.items():
        module = torch.jit.load(str(exported / f"{name}.pt"))
        assert module.model_name == name
        assert module.fps == pytest.approx(100.0) and module.dt == pytest.approx(0.01)
        assert (module.n_inputs, module.n_outputs) == (3, 3)
        assert module.input_names == meta.get("input_names", ["x0", "x1", "x2"])
        assert module.package_version == "0.1.0" and module.dtype_name == "float64"
        assert json.loads(module.metadata_json)["metadata"]["fps"] == meta["fps"]
        n_mean = model.input_scaler.mean if isinstance(model, GPIT2PFL) else model.feature_mean
        torch.testing.assert_close(module.input_mean, n_mean[:3], rtol=0, atol=0)
        if "workspace_bounds" in meta:
            assert module.bounds_source == "metadata"
            expected = torch.tensor(meta["workspace_bounds"]["upper"], dtype=torch.float64)
            torch.testing.assert_close(module.workspace_upper, expected, rtol=0, atol=0)


def test_bounds_fall_back_to_what_the_model_knows(models):
    nn_model, fuzzy = models["neural_network"], models["gp_it2pfl"]
    saved = nn_model.metadata, fuzzy.metadata
    try:
        nn_model.metadata, fuzzy.metadata = {}, {}
        nn_pred, fuzzy_pred = build_predictor(nn_model), build_predictor(fuzzy)
    finally:
        nn_model.metadata, fuzzy.metadata = saved
    assert nn_pred.bounds_source == "training targets"
    torch.testing.assert_close(nn_pred.workspace_lower, nn_model.target_min)
    assert fuzzy_pred.bounds_source == "unknown"
    assert bool(torch.isinf(fuzzy_pred.workspace_upper).all())
    assert fuzzy_pred.input_names == ["x0", "x1", "x2"] and fuzzy_pred.fps == pytest.approx(100)


@pytest.mark.parametrize(
    ("metadata", "message"),
    [
        ({"input_names": ["x", "y"]}, "has 2 names but the model has 3"),
        ({"fps": 50}, "disagrees with the model's fitted dt"),
        ({"workspace_bounds": {"lower": [0, 0, 0], "upper": [1, -1, 1]}}, "lower <= upper"),
        ({"workspace_bounds": [[0, 0], [1, 1]]}, "must give 3 lower and upper bounds"),
        ({"workspace_bounds": [0, 1]}, "must be {'lower'"),
        ({"input_bounds": {"min": [0, 0, "a"], "max": [1, 1, 1]}}, "must hold numbers"),
        ({"input_features": 3}, "must be a string or a list of strings"),
    ],
)
def test_malformed_metadata_is_rejected(models, metadata, message):
    model = models["linear_tsk"]
    saved = model.metadata
    model.metadata = metadata
    try:
        with pytest.raises(ValueError, match=message):
            build_predictor(model)
    finally:
        model.metadata = saved


def test_unfitted_and_foreign_models_are_rejected():
    with pytest.raises(ValueError, match="not fitted"):
        build_predictor(make_model("gp_it2pfl"))
    with pytest.raises(ValueError, match="exportable models: GPIT2PFL"):
        build_predictor(torch.nn.Linear(3, 3))


BAD_CALLS = {
    "2-D x": (lambda m, s: m(torch.zeros(5, 3, dtype=torch.float64)), "must be 3-D"),
    "wrong n": (lambda m, s: m(torch.zeros(1, 5, 4, dtype=torch.float64)), "takes n = 3"),
    "float32": (lambda m, s: m(torch.zeros(1, 5, 3)), "must have dtype float64"),
    "empty": (lambda m, s: m(torch.zeros(1, 0, 3, dtype=torch.float64)), "T >= 1"),
    "nan": (lambda m, s: m(torch.full((1, 2, 3), float("nan"), dtype=torch.float64)), "NaN"),
    "batch": (lambda m, s: m.step(torch.zeros(3, 3, dtype=torch.float64), s), "init_state(3)"),
    "1-D x_t": (lambda m, s: m.step(torch.zeros(3, dtype=torch.float64), s), "must be 2-D"),
    "x_t n": (lambda m, s: m.step(torch.zeros(2, 2, dtype=torch.float64), s), "takes n = 3"),
    "x_t inf": (
        lambda m, s: m.step(torch.full((2, 3), float("inf"), dtype=torch.float64), s),
        "NaN or inf",
    ),
    "batch 0": (lambda m, s: m.init_state(0), "batch >= 1"),
}


@pytest.mark.parametrize("name", ["gp_it2pfl", "neural_network", "gp_regression"])
@pytest.mark.parametrize("case", sorted(BAD_CALLS))
def test_wrong_input_gives_a_clear_error(exported, models, name, case):
    call, message = BAD_CALLS[case]
    module = torch.jit.load(str(exported / f"{name}.pt"))
    with pytest.raises(torch.jit.Error, match=re.escape(message)):
        call(module, module.init_state(2))
    eager = build_predictor(models[name])
    with pytest.raises(ValueError, match=re.escape(message)):
        call(eager, eager.init_state(2))


def test_streams_started_at_different_times_match_eager(models, recorded):
    model, held_out = models["gp_it2pfl"], recorded[3]
    module = torch.jit.script(build_predictor(model))
    a, b = held_out[:60], held_out[200:240]
    state = module.init_state(1)
    first = []
    for t in range(20):  # stream a alone, then b joins with a fresh state
        y_t, state = module.step(a[t : t + 1], state)
        first.append(y_t)
    fresh = module.init_state(1)
    state = tuple(torch.cat([s, f]) for s, f in zip(state, fresh, strict=True))
    joint = []
    for t in range(40):
        y_t, state = module.step(torch.stack([a[20 + t], b[t]]), state)
        joint.append(y_t)
    joint = torch.stack(joint, 1)
    eager_a = model.predict(a, 0.01, causal=True)
    torch.testing.assert_close(torch.cat([torch.cat(first), joint[0]]), eager_a, rtol=0, atol=1e-9)
    torch.testing.assert_close(joint[1], model.predict(b, 0.01, causal=True), rtol=0, atol=1e-9)


def test_forward_in_blocks_equals_one_block(models, recorded):
    predictor = build_predictor(models["gp_it2pfl"])
    x = probe_inputs(models["gp_it2pfl"], batch=3, steps=50, seed=4)
    whole = predictor.forward_details(x)
    assert predictor.core.block_rows >= 150  # one block above
    predictor.core.block_rows = 7  # 150 rows in 22 blocks, the last one short
    for blocked, single in zip(predictor.forward_details(x), whole, strict=True):
        torch.testing.assert_close(blocked, single, rtol=0, atol=1e-12)


def test_frozen_export_keeps_interface_and_numbers(models, tmp_path):
    model = models["gp_it2pfl"]
    frozen = export_model(model, tmp_path / "frozen.pt", freeze=True)
    loaded = torch.jit.load(str(tmp_path / "frozen.pt"))
    x = probe_inputs(model, batch=2, steps=40)
    torch.testing.assert_close(loaded(x), eager_forward(model, x), rtol=0, atol=1e-10)
    assert loaded.n_rules == model.n_rules and loaded.output_names == frozen.output_names
    assert loaded.chi == pytest.approx(float(model.membership.chi.detach()))
    torch.testing.assert_close(loaded.centers, model.membership.centers, rtol=0, atol=0)
    y_t, y_l, y_r, lower, upper, _ = loaded.step_details(x[:, 0], loaded.init_state(2))
    assert lower.shape == (2, model.n_rules) and bool((y_l <= y_r).all())


def test_cached_gp_posterior_matches_the_membership_module(models):
    gp = models["gp_it2pfl"].membership
    generator = torch.Generator().manual_seed(0)
    z = torch.cat(
        [
            torch.randn(200, 3, generator=generator, dtype=torch.float64),
            8.0 * torch.randn(20, 3, generator=generator, dtype=torch.float64),
        ]
    )
    with torch.no_grad():
        lower, upper = CachedGPPosterior(gp)(z, gp.prior(z))
        ref_lower, ref_upper = gp(z)
    torch.testing.assert_close(lower, ref_lower, rtol=0, atol=1e-12)
    torch.testing.assert_close(upper, ref_upper, rtol=0, atol=1e-12)
    assert float((upper - lower).mean()) > 1e-3  # an informative FOU is being compared


@pytest.mark.parametrize("n_rules", [1, 2, 4, 6, 8])
def test_vertex_reduction_equals_switch_point_reduction(n_rules):
    generator = torch.Generator().manual_seed(n_rules)
    shape = (300, 3, n_rules)
    y = torch.randn(shape, generator=generator, dtype=torch.float64)
    upper = torch.rand(shape, generator=generator, dtype=torch.float64)
    lower = upper * torch.rand(shape, generator=generator, dtype=torch.float64)
    lower[:50] = 0.0  # empty lower sums: some vertices have a zero denominator
    upper[50:60] = 0.0  # nothing fires: the unweighted mean
    lower[50:60] = 0.0
    upper[60:80, :, 0] = 0.0  # a rule that does not fire at all
    lower[60:80, :, 0] = 0.0
    y[80:90] = y[80:90, :, :1]  # tied rule outputs
    ours = reduce_vertices(y, lower, upper, vertex_matrix(n_rules, torch.float64))
    reference = karnik_mendel(y, lower, upper, method="exact")
    for a, b in zip(ours, reference, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-12)
    torch.testing.assert_close(ours[0][50:60], y[50:60].mean(-1), rtol=0, atol=1e-12)


def test_vertex_matrix_rejects_large_rule_counts():
    with pytest.raises(ValueError, match="1 <= R <= 8"):
        vertex_matrix(9, torch.float64)


def test_cli_exports_and_verifies(models, tmp_path, capsys):
    models["linear_tsk"].save(tmp_path / "ckpt")
    assert export_main([str(tmp_path / "ckpt"), str(tmp_path / "out" / "m.pt")]) == 0
    out = capsys.readouterr().out
    assert "linear_tsk, 3 -> 3" in out and "parity with the eager model" in out
    assert torch.jit.load(str(tmp_path / "out" / "m.pt")).model_name == "linear_tsk"
    assert export_main([str(tmp_path / "missing"), str(tmp_path / "m.pt")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


@pytest.mark.parametrize(
    "config",
    [
        {"dtype": "float32", "type_reducer": "soft", "temperature": 0.01},
        # > 8 rules: the library's reducer instead of vertex enumeration
        {
            "type_reducer": "km",
            "rls_mode": "global",
            "n_rules": 10,
            "derivatives": "offline",
            "scale_outputs": False,
            "bias": False,
        },
    ],
)
def test_config_variants_export_with_parity(config):
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=200, seed=5)
    model = make_model("gp_it2pfl", gp_observations=32, gp_iterations=5, **config)
    model.fit(data.x, data.y, data.dt, data.episode_index)
    module = torch.jit.script(build_predictor(model))
    x = probe_inputs(model, batch=2, steps=60, seed=1)
    # what the export achieves: float32 1.0e-7 (about one eps), float64 2.8e-16
    tolerance = 1e-6 if config.get("dtype") == "float32" else 1e-13
    reference = eager_forward(model, x)
    torch.testing.assert_close(module(x), reference, rtol=0, atol=tolerance)
    state, steps = module.init_state(2), []
    for t in range(x.shape[1]):
        y_t, state = module.step(x[:, t], state)
        steps.append(y_t)
    torch.testing.assert_close(torch.stack(steps, 1), reference, rtol=0, atol=tolerance)


@pytest.mark.parametrize(
    ("degree", "terms"),
    [(2, ["za", "zv", "zz"]), (3, ["zz"]), (1, ["zv", "za"]), (4, ["zz", "za"])],
)
@pytest.mark.parametrize("bias", [True, False])
def test_fused_regressor_equals_the_blockwise_operator(degree, terms, bias):
    """The one-product regressor against eq 9-10 evaluated block by block."""
    generator = torch.Generator().manual_seed(degree)
    z, v, a = torch.randn(3, 25, 4, generator=generator, dtype=torch.float64)
    alphas = {"za": a, "zv": v, "zz": z}
    blocks = [polynomial_operator_core(z, alphas[t], degree) for t in terms]
    if bias:
        blocks.append(torch.ones_like(z[:, :1]))
    torch.testing.assert_close(
        polynomial_regressor_core(z, v, a, degree, bias, terms),
        torch.cat(blocks, -1),
        rtol=1e-13,
        atol=1e-13,
    )


def test_default_export_takes_the_low_rank_variance_where_it_passes_its_check(
    tmp_path, monkeypatch
):
    """export_model's default: the rank-r GP variance within LOW_RANK_CHECK of the exact export;
    low_rank=False (or a failed check) keeps the exact solve, equal to the eager model."""
    from torch_it2pf.export import exporter

    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=300, seed=6)
    # m = 256 observations, length scales about 1.2 after 30 steps: rank about 70
    model = make_model("gp_it2pfl", n_rules=4, gp_iterations=30)
    model.fit(data.x, data.y, data.dt, data.episode_index)
    default = export_model(model, tmp_path / "default.pt")
    exact = export_model(model, tmp_path / "exact.pt", low_rank=False)
    assert 0 < default.core.gp.basis.shape[-1] < 128 and exact.core.gp.basis.numel() == 0
    x = probe_inputs(model, batch=2, steps=100, seed=3)
    ours, reference = default.forward_details(x), exact.forward_details(x)
    for a, b in zip(ours, reference, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=exporter.LOW_RANK_CHECK)
    torch.testing.assert_close(reference[0], eager_forward(model, x), rtol=0, atol=1e-13)
    monkeypatch.setattr(exporter, "LOW_RANK_CHECK", 0.0)  # no projection is that close
    assert export_model(model, tmp_path / "checked.pt").core.gp.basis.numel() == 0
