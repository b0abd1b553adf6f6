"""Every console script reports an edited or corrupt checkpoint as one ``error:`` line, status 2."""

import json

import pytest
import torch

from torch_it2pf._checkpoint import CONFIG_FILE, TENSORS_FILE, load_checkpoint, save_checkpoint
from torch_it2pf.cli import assist as assist_cli
from torch_it2pf.cli import evaluate as eval_cli
from torch_it2pf.cli import export as export_cli
from torch_it2pf.cli import tune as tune_cli
from torch_it2pf.registry import make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.set_num_threads(1)
    data = make_coupled_limb_benchmark(n_episodes=2, samples_per_episode=300, seed=8)
    model = make_model("gp_it2pfl", n_rules=2, gp_observations=16, gp_iterations=3)
    model.fit(data.x, data.y, data.dt, data.episode_index)
    return model.save(tmp_path_factory.mktemp("cli") / "ckpt")


def _header_edit(change):
    def edit(target):
        header = json.loads((target / CONFIG_FILE).read_text())
        change(header)
        (target / CONFIG_FILE).write_text(json.dumps(header))

    return edit


def _nan_consequent(target):
    kind, config, tensors, extra = load_checkpoint(target)
    tensors["rls.H"][0, 0, 0] = float("nan")
    save_checkpoint(target, kind, config, tensors, extra)


EDITS = {
    "n_rules=-1": _header_edit(lambda h: h["extra"].update(n_rules=-1)),
    "n_observations=4000": _header_edit(lambda h: h["extra"].update(n_observations=4000)),
    "manifest is a list": _header_edit(lambda h: h.update(tensors=[1, 2])),
    "format_version '1'": _header_edit(lambda h: h.update(format_version="1")),
    "nested JSON": lambda t: (t / CONFIG_FILE).write_text("[" * 50_000 + "]" * 50_000),
    "truncated tensors": lambda t: (t / TENSORS_FILE).write_bytes(
        (t / TENSORS_FILE).read_bytes()[:100]
    ),
    "NaN consequent": _nan_consequent,
}


def _run(cli, path, tmp_path):
    argv = {
        "eval": ["--checkpoints", str(path), "--output_dir", str(tmp_path / "eval")],
        "tune": ["--checkpoint", str(path), "--output_dir", str(tmp_path / "tune")],
        "export": [str(path), str(tmp_path / "m.pt")],
        "assist": ["--task", "ball", "--checkpoint", str(path), "--episodes", "1"],
    }[cli]
    main = {
        "eval": eval_cli.main,
        "tune": tune_cli.main,
        "export": export_cli.main,
        "assist": assist_cli.main,
    }[cli]
    try:
        return main(argv)
    except SystemExit as exit_:
        return exit_.code


@pytest.mark.parametrize("edit", list(EDITS))
@pytest.mark.parametrize("cli", ["eval", "tune", "export", "assist"])
def test_malformed_checkpoint_is_one_error_line(checkpoint, tmp_path, capsys, cli, edit):
    target = tmp_path / "ckpt"
    target.mkdir()
    for file in (CONFIG_FILE, TENSORS_FILE):
        (target / file).write_bytes((checkpoint / file).read_bytes())
    EDITS[edit](target)
    assert _run(cli, target, tmp_path) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in err[0], err
    assert not (tmp_path / "m.pt").exists()
