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

import argparse
import os
import sys
from pathlib import Path

import torch

from torch_it2pf.cli._errors import one_line
from torch_it2pf.export import export_model
from torch_it2pf.export.verify import check_parity, probe_inputs
from torch_it2pf.registry import load_model

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``it2pf-export``."""
    parser = argparse.ArgumentParser(prog="it2pf-export", description=__doc__.split("\n")[0])
    parser.add_argument("checkpoint", type=Path, help="checkpoint directory (model's save)")
    parser.add_argument("output", type=Path, help="TorchScript file to write, e.g. model.pt")
    parser.add_argument(
        "--freeze",
        action="store_true",
        help="torch.jit.freeze the module (buffers become constants)",
    )
    parser.add_argument(
        "--no-verify",
        dest="verify",
        action="store_false",
        help="skip the parity check against the eager model",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=1e-5,
        help="largest allowed |exported - eager| in output units (default 1e-5)",
    )
    parser.add_argument(
        "--probe-steps",
        type=int,
        default=200,
        help="samples per probe trajectory of the parity check (default 200)",
    )
    parser.add_argument(
        "--low-rank",
        dest="low_rank",
        action="store_true",
        help="GP-IT2PFL: low-rank GP variance (about 1.7x faster step, "
        "predictions within about 1e-10; checked by the parity test)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (default 1: these small matrices run fastest on "
        "one thread, see README 'Speed')",
    )
    return parser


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
    args = build_parser().parse_args(argv)
    temp = args.output.with_name(f".{args.output.name}.tmp-{os.getpid()}")
    try:
        if args.probe_steps < 3:
            raise ValueError(f"--probe-steps must be >= 3, got {args.probe_steps}")
        if args.threads < 1:
            raise ValueError(f"--threads must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)
        if args.output.is_dir():
            raise ValueError(f"{args.output} is a directory; give the file to write")
        model = load_model(args.checkpoint)
        export_model(model, temp, freeze=args.freeze, low_rank=args.low_rank)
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
        os.replace(temp, args.output)
    except (ValueError, OSError, RuntimeError) as err:  # torch.jit.Error is a RuntimeError
        print(f"error: {one_line(err)}", file=sys.stderr)
        return 2
    finally:
        temp.unlink(missing_ok=True)
    print(_summary(loaded, args.output))
    if deviation is not None:
        print(
            f"  parity with the eager model on 2 x {args.probe_steps} probe samples: max |diff| "
            f"forward {deviation['forward']:.2e}, step {deviation['step']:.2e}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
