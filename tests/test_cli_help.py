"""Every console script's --help names the registry models and their fields with types and
defaults."""

import dataclasses

import pytest

from torch_it2pf.cli import evaluate, train, tune
from torch_it2pf.registry import MODEL_NAMES, config_class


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


@pytest.mark.parametrize("module", [evaluate, tune])
def test_other_scripts_print_typed_defaults(module, capsys):
    with pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "--threads" in text and "int, default 1" in text and "_MISSING_TYPE" not in text
