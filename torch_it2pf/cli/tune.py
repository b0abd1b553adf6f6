"""``it2pf-tune``: fine-tune a GP-IT2PFL checkpoint's hyperparameters by gradient.

Example::

    it2pf-tune --checkpoint outputs/ball/checkpoint --validation 0.25 --steps 40 \\
        --output_dir outputs/ball_tuned

Validation episodes are carved from the checkpoint's training episodes; the objective is the
validation MSE of the model with its consequents re-fitted by the differentiable RLS
(:mod:`torch_it2pf.training.tuning`). Options are the fields of
:class:`~torch_it2pf.training.config.TuneConfig`; the dataset, selections and split default to the
checkpoint's. A model with another type reducer is switched to the soft one (tuning differentiates
through it), and the command says so. Errors print one ``error: ...`` line and exit with status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import torch

from torch_it2pf._checkpoint import read_header
from torch_it2pf.training.command_line import parse_args, run_cli
from torch_it2pf.training.config import TuneConfig
from torch_it2pf.training.tuner import tune

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    args = sys.argv[1:] if argv is None else list(argv)

    def run() -> int:
        config = parse_args(TuneConfig, args, "it2pf-tune", __doc__.split("\n")[0])
        torch.set_num_threads(config.threads)
        before = read_header(config.checkpoint).config.get("type_reducer")
        after = tune(config).model.config
        if after.type_reducer != before:
            print(
                f"note: the tuned checkpoint uses type_reducer={after.type_reducer!r} "
                f"(temperature {after.temperature:.3g}) instead of {before!r}: gradient "
                f"tuning needs the differentiable reducer"
            )
        return 0

    return run_cli(run)


if __name__ == "__main__":
    sys.exit(main())
