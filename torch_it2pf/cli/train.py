"""``it2pf-train``: fit a registry model on any LeRobot v3 dataset on disk.

Example::

    it2pf-train --dataset.root datasets/hand_foot_ball \\
        --dataset.repo_id torch-it2pf/hand_foot_ball \\
        --input observation.leader_ee --output observation.follower_ee \\
        --model.name gp_it2pfl --model.n_rules 4 --split.test 0.2 --output_dir outputs/ball

or ``it2pf-train --config trainers/hand_foot_ball.json`` (later options override the file).
Options are the fields of :class:`~torch_it2pf.training.config.TrainConfig` in dotted form; see
:mod:`torch_it2pf.training.trainer` for what is written. An ``--output_dir`` that already holds a
run is refused unless ``--overwrite`` is given; the new run then replaces it whole once complete.
``--threads`` (default 1) sets torch's CPU threads. Errors print one ``error: ...`` line and exit
with status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import torch

from torch_it2pf.training.command_line import parse_args, run_cli
from torch_it2pf.training.config import TrainConfig
from torch_it2pf.training.trainer import check_output_dir, train

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    args = sys.argv[1:] if argv is None else list(argv)

    def run() -> int:
        config = parse_args(TrainConfig, args, "it2pf-train", __doc__.split("\n")[0])
        check_output_dir(config.output_dir, config.overwrite)
        torch.set_num_threads(config.threads)
        train(config, replace=config.overwrite)
        return 0

    return run_cli(run)


if __name__ == "__main__":
    sys.exit(main())
