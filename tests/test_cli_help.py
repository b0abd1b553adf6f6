"""Every console script's --help names the registry models and their fields with types and
defaults."""

import dataclasses

import pytest

from torch_it2pf.cli import assist, evaluate, export, train, tune
from torch_it2pf.cli.export import ExportConfig
from torch_it2pf.registry import MODEL_NAMES, config_class
from torch_it2pf.training.command_line import parse_args


@pytest.mark.parametrize("module", [train])
def test_train_help_lists_every_model_and_field(module, capsys):
    with pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert all(name in text for name in MODEL_NAMES)
    for name in MODEL_NAMES:
        for f in dataclasses.fields(config_class(name)):
            default = f.default_factory() if f.default is dataclasses.MISSING else f.default
            rows = [
                row
                for row in text.splitlines()
                if f"--model.{f.name} " in row and f"default {default!r}" in row and name in row
            ]
            assert rows, f"--model.{f.name} of {name}"


@pytest.mark.parametrize("module", [evaluate, tune, export, assist])
def test_other_scripts_print_typed_defaults(module, capsys):
    with pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "--threads" in text and "int, default 1" in text and "_MISSING_TYPE" not in text


def test_one_parser_reads_positionals_hyphens_and_negated_flags():
    """argparse-style spellings the scripts documented before keep working in the one parser."""
    config = parse_args(
        ExportConfig,
        ["ckpt", "out.pt", "--no-verify", "--probe-steps", "7", "--low_rank"],
        "it2pf-export",
        "",
        ("checkpoint", "output"),
    )
    assert config == ExportConfig("ckpt", "out.pt", verify=False, probe_steps=7, low_rank=True)
    with pytest.raises(ValueError, match="unexpected argument 'extra'"):
        parse_args(ExportConfig, ["a", "b", "extra"], "it2pf-export", "", ("checkpoint", "output"))
    with pytest.raises(ValueError, match="--probe-steps must be >= 3"):
        parse_args(
            ExportConfig,
            ["a", "b", "--probe_steps=2"],
            "it2pf-export",
            "",
            ("checkpoint", "output"),
        )
    with pytest.raises(ValueError, match="give the checkpoint and the file to write"):
        parse_args(ExportConfig, ["a"], "it2pf-export", "", ("checkpoint", "output"))
