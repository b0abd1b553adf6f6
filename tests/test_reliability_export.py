"""it2pf-export and export_model on bad models and checkpoints: one-line errors, no files left."""

import json

import pytest
import torch

from torch_it2pf._checkpoint import CONFIG_FILE, load_checkpoint, save_checkpoint
from torch_it2pf.cli.export import main as export_main
from torch_it2pf.export import export_model
from torch_it2pf.registry import make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.set_num_threads(1)
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=300, seed=4)
    model = make_model("linear_tsk", n_rules=3).fit(data.x, data.y, data.dt, data.episode_index)
    return model, model.save(tmp_path_factory.mktemp("export") / "ckpt")


def _files(folder):
    return sorted(p.name for p in folder.iterdir())


def test_nan_model_is_not_exported(checkpoint, tmp_path):
    model, _ = checkpoint
    broken = make_model("linear_tsk", n_rules=3)
    broken._allocate(model.n_inputs, model.n_outputs, model.n_rules, 0, model.dt)
    broken.load_state_dict(model.state_dict())
    with torch.no_grad():
        broken.rls.H[1, 0, 0] = float("nan")
    with pytest.raises(ValueError, match=r"consequents'\] hold NaN or inf"):
        export_model(broken, tmp_path / "m.pt")
    assert _files(tmp_path) == []


def test_cli_nan_checkpoint_is_one_error_line_and_no_file(checkpoint, tmp_path, capsys):
    _, path = checkpoint
    kind, config, tensors, extra = load_checkpoint(path)
    tensors["rls.H"][0, 0, 0] = float("nan")
    bad = save_checkpoint(tmp_path / "bad", kind, config, tensors, extra)
    assert export_main([str(bad), str(tmp_path / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "NaN" in err
    assert _files(tmp_path) == ["bad"]


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("extra", "n_rules", -1),
        ("extra", "n_observations", 10**6),
        ("root", "tensors", [1]),
        ("root", "format_version", True),
    ],
)
def test_cli_edited_checkpoint_is_one_error_line(checkpoint, tmp_path, capsys, section, key, value):
    _, path = checkpoint
    target = tmp_path / "c"
    target.mkdir()
    for file in path.iterdir():
        (target / file.name).write_bytes(file.read_bytes())
    header = json.loads((target / CONFIG_FILE).read_text())
    (header if section == "root" else header[section])[key] = value
    (target / CONFIG_FILE).write_text(json.dumps(header))
    assert export_main([str(target), str(tmp_path / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert not (tmp_path / "m.pt").exists()


def test_cli_parity_failure_exits_1_and_keeps_the_earlier_file(checkpoint, tmp_path, capsys):
    _, path = checkpoint
    out = tmp_path / "m.pt"
    out.write_bytes(b"earlier export")
    assert export_main([str(path), str(out), "--tolerance", "-1"]) == 1
    assert "deviates from the eager model" in capsys.readouterr().err
    assert out.read_bytes() == b"earlier export" and _files(tmp_path) == ["m.pt"]


def test_cli_no_verify_freeze_probe_steps_and_bounds_text(checkpoint, tmp_path, capsys):
    _, path = checkpoint
    out = tmp_path / "m.pt"
    assert export_main([str(path), str(out), "--no-verify", "--freeze"]) == 0
    text = capsys.readouterr().out
    assert "parity" not in text and "workspace bounds: unknown (infinite" in text
    module = torch.jit.load(str(out))
    assert module.model_name == "linear_tsk"
    x = torch.zeros(1, 4, 3, dtype=torch.float64)
    assert module(x).shape == (1, 4, 3)
    assert export_main([str(path), str(out), "--probe-steps", "5"]) == 0
    assert "2 x 5 probe samples" in capsys.readouterr().out
    assert export_main([str(path), str(out), "--probe-steps", "2"]) == 2
    assert "--probe-steps must be >= 3" in capsys.readouterr().err
    assert export_main([str(path), str(tmp_path), "--threads", "1"]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_exported_steps_do_not_require_grad(tmp_path):
    """A deployed module computes no gradients (the network's step output used to require grad)."""
    from torch_it2pf import make_model
    from torch_it2pf.export import export_model
    from torch_it2pf.synthetic import make_coupled_limb_benchmark

    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=200, seed=4)
    for name, options in [
        ("neural_network", {"max_epochs": 3, "progress": False}),
        ("linear_tsk", {}),
    ]:
        model = make_model(name, **options).fit(data.x, data.y, data.dt, data.episode_index)
        module = export_model(model, tmp_path / f"{name}.pt")
        y_t, _ = module.step(data.x[:1], module.init_state(1))
        assert not y_t.requires_grad and not module(data.x[None, :5]).requires_grad


def test_low_rank_export_matches_the_exact_model(tmp_path):
    """it2pf-export --low-rank: the projected GP variance keeps the predictions."""
    from torch_it2pf import GPIT2PFL, GPIT2PFLConfig
    from torch_it2pf.cli.export import main as export_main
    from torch_it2pf.export.verify import eager_forward, probe_inputs
    from torch_it2pf.synthetic import make_coupled_limb_benchmark

    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=300, seed=7)
    # the default m = 256 observations: a projection of rank < m / 2 pays
    model = GPIT2PFL(GPIT2PFLConfig(gp_iterations=20))
    model.fit(data.x, data.y, data.dt, data.episode_index)
    path = model.save(tmp_path / "ckpt")
    assert (
        export_main([str(path), str(tmp_path / "low.pt"), "--low-rank", "--tolerance", "1e-8"]) == 0
    )
    module = torch.jit.load(str(tmp_path / "low.pt"))
    x = probe_inputs(model, batch=2, steps=50)
    torch.testing.assert_close(module(x), eager_forward(model, x), rtol=0, atol=1e-8)
    assert 0 < module.core.gp.basis.shape[-1] < model.membership.chol.shape[-1]
