"""it2pf-export: write the deployable predictor of a fitted checkpoint (``docs/deployment.md``).

``it2pf-export CKPT OUT.pt`` loads any checkpoint written by a registry model's ``save``
(GP-IT2PFL, its ablations, the neural network, GP regression), scripts its predictor
(:func:`torch_it2pf.export.export_model`), saves it, reloads the file and checks that its batch
``forward`` and its streaming ``step`` reproduce the eager model on probe trajectories within
``--tolerance`` (exit status 1 if not). For GP-IT2PFL and its ablations ``--format program``
writes the streaming step as a ``torch.export`` program and ``--format aoti`` as an AOTInductor
package (compiled ahead of time, 13-19 s on a 2-core CPU, a C++ compiler needed; the fastest
batch-1 step), both for a static ``--batch`` of streams and checked the same way on their ``step``
(:mod:`torch_it2pf.export.exported_program`). Errors (missing or invalid checkpoint, a model
holding NaN, a format the model has not, unwritable output) print ``error: ...`` and exit with
status 2. The file is written under a temporary name and renamed to ``OUT`` only once it passed
the check, so a failed export leaves no file and an earlier ``OUT`` untouched.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from torch_it2pf._validation import check_at_least
from torch_it2pf.cli._errors import one_line
from torch_it2pf.export import export_model
from torch_it2pf.export.exported_program import (
    CompiledStep,
    export_package,
    export_program,
    load_package,
    load_program,
)
from torch_it2pf.export.exporter import write_replacing
from torch_it2pf.export.verify import check_parity, check_step_parity, probe_inputs
from torch_it2pf.models import GPIT2PFL
from torch_it2pf.registry import load_model
from torch_it2pf.training.command_line import parse_args

__all__ = ["ExportConfig", "main"]


@dataclass
class ExportConfig:
    """Options of ``it2pf-export``.

    Attributes:
        checkpoint: checkpoint directory (a model's save), the first bare argument.
        output: file to write, e.g. model.pt (TorchScript) or step.pt2, the second bare argument.
        format: torchscript (every model), program (torch.export) or aoti (AOTInductor
            package): the last two GP-IT2PFL and its ablations, the streaming step only.
        batch: program / aoti: the static number of streams a step takes.
        freeze: torchscript: torch.jit.freeze the module (buffers become constants).
        verify: check parity against the eager model (--no-verify skips it).
        tolerance: largest allowed |exported - eager| in output units.
        probe_steps: samples per probe trajectory of the parity check (>= 3).
        low_rank: GP-IT2PFL: low-rank GP variance even where its firing bounds were not checked
            against the exact ones (by default it is used where they agree, see export_model).
        exact: GP-IT2PFL: the exact GP variance (the eager model's numbers to rounding).
        threads: torch CPU threads (1: these small matrices run fastest on one thread).
    """

    checkpoint: str = ""
    output: str = ""
    format: str = "torchscript"
    batch: int = 1
    freeze: bool = False
    verify: bool = True
    tolerance: float = 1e-5
    probe_steps: int = 200
    low_rank: bool = False
    exact: bool = False
    threads: int = 1

    def __post_init__(self) -> None:
        check_at_least("--probe-steps", self.probe_steps, 3)
        check_at_least("--threads", self.threads, 1)
        check_at_least("--batch", self.batch, 1)
        if self.format not in FORMATS:
            raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {self.format!r}")
        if self.freeze and self.format != "torchscript":
            raise ValueError("--freeze applies to --format torchscript")
        if self.batch != 1 and self.format == "torchscript":
            raise ValueError("--batch applies to --format program and aoti (TorchScript takes any)")
        if self.low_rank and self.exact:
            raise ValueError("--low-rank and --exact exclude each other")
        if not self.checkpoint or not self.output:
            raise ValueError("give the checkpoint and the file to write: it2pf-export CKPT OUT.pt")


#: The formats of ``--format``.
FORMATS = ("torchscript", "program", "aoti")

_BOUNDS = {
    "metadata": "from the checkpoint's metadata (workspace_bounds)",
    "training targets": "the range of the training targets",
    "unknown": "unknown (infinite: the safety layer cannot clip to a workspace)",
}


#: The export's facts the summary prints (the TorchScript predictor's attribute names, the keys
#: of a program's or package's metadata).
_FACTS = (
    "model_name",
    "n_inputs",
    "n_outputs",
    "dtype_name",
    "fps",
    "package_version",
    "input_features",
    "input_names",
    "output_features",
    "output_names",
    "bounds_source",
)


def _summary(facts: dict, path: Path, methods: str) -> str:
    """What was written: ``facts`` holds :data:`_FACTS`."""
    lines = [
        f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB): {facts['model_name']}, "
        f"{facts['n_inputs']} -> {facts['n_outputs']}, {facts['dtype_name']}, "
        f"{facts['fps']:g} fps, torch-it2pf {facts['package_version']}",
        f"  inputs  {facts['input_features'] or '-'} {facts['input_names']}",
        f"  outputs {facts['output_features'] or '-'} {facts['output_names']}",
        f"  workspace bounds: {_BOUNDS.get(facts['bounds_source'], facts['bounds_source'])}",
        methods,
    ]
    return "\n".join(line for line in lines if line)


@dataclass
class _Written:
    """An export written to its temporary file: ``check(probes (batch, T, n))`` gives its
    deviation from the eager model; ``facts`` and ``methods`` describe it."""

    check: Callable[[torch.Tensor], dict[str, float]]
    batch: int
    facts: dict
    methods: str


def _torchscript(args: ExportConfig, model, temp: Path, low_rank: bool | None) -> _Written:
    export_model(model, temp, freeze=args.freeze, low_rank=low_rank)
    loaded = torch.jit.load(str(temp))
    methods = ""
    if hasattr(loaded, "n_rules"):
        methods = (
            f"  {loaded.n_rules} rules, membership {loaded.membership}, type reducer "
            f"{loaded.type_reducer}; methods forward, forward_details, init_state, step, "
            "step_details"
        )
    facts = {name: getattr(loaded, name) for name in _FACTS}
    return _Written(lambda x: check_parity(model, loaded, x), 2, facts, methods)


def _streaming_step(args: ExportConfig, model, temp: Path, low_rank: bool | None) -> _Written:
    if not isinstance(model, GPIT2PFL):
        raise ValueError(
            f"--format {args.format} writes GP-IT2PFL (or an ablation) only; this checkpoint "
            f"holds a {type(model).__name__}: use --format torchscript"
        )
    loaded: CompiledStep
    if args.format == "aoti":
        if shutil.which("c++") is None and shutil.which("g++") is None:
            raise ValueError("--format aoti compiles C++: no c++ or g++ on PATH")
        export_package(model, temp, batch=args.batch, low_rank=low_rank)
        loaded = load_package(temp)
    else:
        export_program(model, temp, batch=args.batch, low_rank=low_rank)
        loaded = load_program(temp)
    meta = loaded.metadata
    methods = (
        f"  {meta['n_rules']} rules, GP variance {meta['gp_variance']}; a step of "
        f"{meta['batch']} stream(s) (static): (x_t, mean, cov, started) -> (y, y_l, y_r, lower, "
        "upper, mean, cov)"
    )
    return _Written(lambda x: check_step_parity(model, loaded, x), args.batch, meta, methods)


class _Deviates(Exception):
    """The written file failed the parity check (exit status 1)."""


def _listed(deviation: dict[str, float]) -> str:
    return ", ".join(f"{name} {value:.2e}" for name, value in deviation.items())


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parse_args(
            ExportConfig, argv, "it2pf-export", __doc__.split("\n")[0], ("checkpoint", "output")
        )
    except ValueError as err:
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
    output = Path(args.output)
    written: _Written | None = None
    deviation: dict[str, float] | None = None

    def write_checked(model, temp: Path) -> None:
        nonlocal written, deviation
        low_rank = False if args.exact else (True if args.low_rank else None)
        write = _torchscript if args.format == "torchscript" else _streaming_step
        written = write(args, model, temp, low_rank)
        probes = probe_inputs(model, batch=written.batch, steps=args.probe_steps)
        deviation = written.check(probes) if args.verify else None
        if deviation is not None and not max(deviation.values()) <= args.tolerance:
            raise _Deviates(
                f"the export deviates from the eager model by {max(deviation.values()):.3g} > "
                f"--tolerance {args.tolerance:g} ({_listed(deviation)}); nothing written"
            )

    try:
        torch.set_num_threads(args.threads)
        if output.is_dir():
            raise ValueError(f"{output} is a directory; give the file to write")
        if args.format == "aoti" and output.suffix != ".pt2":
            raise ValueError(f"an AOTInductor package is a .pt2 file, got {output.name}")
        model = load_model(args.checkpoint)
        # renamed into place only once it passed the check
        write_replacing(lambda temp: write_checked(model, temp), output)
    except _Deviates as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except (ValueError, OSError, RuntimeError) as err:  # torch.jit.Error is a RuntimeError
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
    assert written is not None
    print(_summary(written.facts, output, written.methods))
    if deviation is not None:
        print(
            f"  parity with the eager model on {written.batch} x {args.probe_steps} probe samples: "
            f"max |diff| {_listed(deviation)}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
