"""it2pf-export: write the TorchScript predictor of a fitted checkpoint (``docs/deployment.md``).

``it2pf-export CKPT OUT.pt`` loads any checkpoint written by a registry model's ``save``
(GP-IT2PFL, its ablations, the neural network, GP regression), scripts its predictor
(:func:`torch_it2pf.export.export_model`), saves it, reloads the file and checks that its batch
``forward`` and its streaming ``step`` reproduce the eager model on probe trajectories within
``--tolerance`` (exit status 1 if not). Errors (missing or invalid checkpoint, a model holding NaN,
unwritable output) print ``error: ...`` and exit with status 2. The file is written under a
temporary name and renamed to ``OUT.pt`` only once it passed the check, so a failed export leaves
no file and an earlier ``OUT.pt`` untouched.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import torch

from torch_it2pf._validation import check_at_least
from torch_it2pf.cli._errors import one_line
from torch_it2pf.export import export_model
from torch_it2pf.export.verify import check_parity, probe_inputs
from torch_it2pf.registry import load_model
from torch_it2pf.training.command_line import parse_args

__all__ = ["ExportConfig", "main"]


@dataclass
class ExportConfig:
    """Options of ``it2pf-export``.

    Attributes:
        checkpoint: checkpoint directory (a model's save), the first bare argument.
        output: TorchScript file to write, e.g. model.pt, the second bare argument.
        freeze: torch.jit.freeze the module (buffers become constants).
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
        if self.low_rank and self.exact:
            raise ValueError("--low-rank and --exact exclude each other")
        if not self.checkpoint or not self.output:
            raise ValueError("give the checkpoint and the file to write: it2pf-export CKPT OUT.pt")


_BOUNDS = {
    "metadata": "from the checkpoint's metadata (workspace_bounds)",
    "training targets": "the range of the training targets",
    "unknown": "unknown (infinite: the safety layer cannot clip to a workspace)",
}


def _summary(module: torch.jit.ScriptModule, path: Path) -> str:
    lines = [
        f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB): {module.model_name}, "
        f"{module.n_inputs} -> {module.n_outputs}, {module.dtype_name}, "
        f"{module.fps:g} fps, torch-it2pf {module.package_version}",
        f"  inputs  {module.input_features or '-'} {module.input_names}",
        f"  outputs {module.output_features or '-'} {module.output_names}",
        f"  workspace bounds: {_BOUNDS.get(module.bounds_source, module.bounds_source)}",
    ]
    if hasattr(module, "n_rules"):
        lines.append(
            f"  {module.n_rules} rules, membership {module.membership}, type reducer "
            f"{module.type_reducer}; methods forward, forward_details, init_state, "
            "step, step_details"
        )
    return "\n".join(lines)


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
    temp = output.with_name(f".{output.name}.tmp-{os.getpid()}")
    try:
        torch.set_num_threads(args.threads)
        if output.is_dir():
            raise ValueError(f"{output} is a directory; give the file to write")
        model = load_model(args.checkpoint)
        low_rank = False if args.exact else (True if args.low_rank else None)
        export_model(model, temp, freeze=args.freeze, low_rank=low_rank)
        loaded = torch.jit.load(str(temp))
        deviation = (
            check_parity(model, loaded, probe_inputs(model, steps=args.probe_steps))
            if args.verify
            else None
        )
        if deviation is not None and not max(deviation.values()) <= args.tolerance:
            print(
                f"error: the export deviates from the eager model by "
                f"{max(deviation.values()):.3g} > --tolerance {args.tolerance:g} (forward "
                f"{deviation['forward']:.2e}, step {deviation['step']:.2e}); nothing written",
                file=sys.stderr,
            )
            return 1
        os.replace(temp, output)
    except (ValueError, OSError, RuntimeError) as err:  # torch.jit.Error is a RuntimeError
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
    finally:
        temp.unlink(missing_ok=True)
    print(_summary(loaded, output))
    if deviation is not None:
        print(
            f"  parity with the eager model on 2 x {args.probe_steps} probe samples: max |diff| "
            f"forward {deviation['forward']:.2e}, step {deviation['step']:.2e}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
