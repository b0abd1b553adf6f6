"""``it2pf-eval``: evaluate checkpoints on a dataset split and compare them Table I-style.

Example::

    it2pf-eval --checkpoints outputs/ball/checkpoint,outputs/ball_nn/checkpoint \\
        --labels GP-IT2PFL,NN --output_dir outputs/ball_eval

The dataset, selections and split default to what the first checkpoint records; override them
with ``--dataset.root``, ``--input``, ``--output``, ``--split.*`` and pick the part with
``--part test|val|train``. Options are the fields of
:class:`~torch_it2pf.training.config.EvalConfig`. Errors print one ``error: ...`` line and exit
with status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import torch

from torch_it2pf.training.command_line import parse_args, run_cli
from torch_it2pf.training.config import EvalConfig
from torch_it2pf.training.evaluator import evaluate

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    args = sys.argv[1:] if argv is None else list(argv)

    def run() -> int:
        config = parse_args(EvalConfig, args, "it2pf-eval", __doc__.split("\n")[0])
        torch.set_num_threads(config.threads)
        evaluate(config)
        return 0

    return run_cli(run)


if __name__ == "__main__":
    sys.exit(main())
