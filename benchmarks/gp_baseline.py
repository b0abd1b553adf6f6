"""GP regression baseline: the exact GP on a training subset against the sparse GP (SGPR) on
every sample, fit time and held-out accuracy.

On the synthetic coupled-limb benchmark (1000-sample episodes, two held-out episodes), for
N = 2000 and 1e4 training samples: the exact GP (``method="exact"``, GPyTorch, 100 Adam steps on
a random subset of ``max_train_points`` = 500 or 1000 samples: an exact GP on all 2000 took
minutes) and the sparse GP (``method="sparse"``, M = 128 or 256 inducing inputs, hyperparameters
by L-BFGS on a 2000-sample subset, conditioned on all N). Reports the fit time, the held-out
mean axis RMSE (Table I's metric) and the RMSE between each model's predictions and the exact
GP's on the same N.

Runs single-threaded unless ``--threads`` says otherwise.

Run: ``python benchmarks/gp_baseline.py [--quick] [--threads N]``.
"""

from __future__ import annotations

import os
import time

import numpy as np
from _common import (
    base_parser,
    load_average_since,
    parse_args,
    print_table,
    save_results,
)
from model import benchmark_data

from torch_it2pf.metrics import mean_axis_rmse
from torch_it2pf.registry import make_model


def variants(quick: bool) -> list[tuple[str, dict]]:
    if quick:
        return [
            ("exact m=100", {"max_train_points": 100, "training_iterations": 5}),
            (
                "sparse M=32",
                {
                    "method": "sparse",
                    "inducing_points": 32,
                    "max_train_points": 200,
                    "training_iterations": 5,
                },
            ),
        ]
    return [
        ("exact m=500", {"max_train_points": 500}),
        ("exact m=1000", {"max_train_points": 1000}),
        ("sparse M=128", {"method": "sparse", "inducing_points": 128}),
        ("sparse M=256", {"method": "sparse", "inducing_points": 256}),
    ]


def main() -> None:
    args = parse_args(base_parser(__doc__.splitlines()[0]), default_threads=1)
    load_start = os.getloadavg()[0]
    sizes = (1000,) if args.quick else (2000, 10_000)
    rows = []
    for n in sizes:
        train, test = benchmark_data(n, 2)
        predictions = {}
        for label, config in variants(args.quick):
            start = time.perf_counter()
            model = make_model("gp_regression", progress=False, **config).fit(
                train.x, train.y, train.dt, train.episode_index
            )
            seconds = time.perf_counter() - start
            pred = model.predict(test.x, test.dt, test.episode_index).numpy()
            predictions[label] = pred
            rows.append(
                {
                    "n": n,
                    "model": label,
                    "fit_s": seconds,
                    "held_out_rmse": mean_axis_rmse(test.y.numpy(), pred),
                }
            )
        exact = [label for label, config in variants(args.quick) if "method" not in config]
        reference = predictions[exact[-1]]
        for row in rows[-len(predictions) :]:
            row["rmse_vs_exact"] = float(
                np.sqrt(np.mean((predictions[row["model"]] - reference) ** 2))
            )
    print("\nGP regression baseline: exact (subset) against sparse (all samples), one thread")
    print_table(
        rows,
        [
            ("n", "N", "d"),
            ("model", "model", "s"),
            ("fit_s", "fit s", ".1f"),
            ("held_out_rmse", "held-out RMSE", ".4f"),
            ("rmse_vs_exact", "RMSE vs the largest exact", ".4f"),
        ],
    )
    load = load_average_since(load_start)
    save_results(args, "gp_baseline", {"rows": rows, "load_average": load})


if __name__ == "__main__":
    main()
