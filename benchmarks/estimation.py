"""Throughput of the estimation core: RLS-DFF (eq 12-14), the UKF and the DerivativeFilter.

* RLS-DFF: :meth:`torch_it2pf.optim.RLSDFF.fit` (validation included, no autograd recording) over
  N samples for each rule count l and regressor size D (p = 3 outputs, float64); the figure is
  N / median time, in samples (steps) per second. Once with forgetting (``beta* = 1``, the
  recursion) and once without (``beta* = 0``, the model's default, fitted in closed form by
  weighted least squares). One extra section times ``fit`` plus
  ``backward`` to the hyperparameters for the model's sizes (l = 4, D = 28 and 49).
* UKF: :meth:`torch_it2pf.filtering.UnscentedKalmanFilter.filter` on the 3-D constant-acceleration
  model (s = 9 states, m = 3 measurements) over T samples of a batch of B sequences; steps per
  second = T / median time (each step advances all B sequences).
* DerivativeFilter: ``step`` over T samples of a ``(B, 3)`` stream, eager and TorchScript.
* Local vs global RLS (:mod:`torch_it2pf.optim.global_rls`) on a synthetic Takagi-Sugeno system
  ``y = sum_j lambda_j H^j Z + noise`` (l = 4 rules with FCM grades of 3-D inputs as
  ``lambda``, random-feature regressors Z of size D, p = 3): held-out RMSE of the blended output
  and fit speed, default hyperparameters.

Run: ``python benchmarks/estimation.py [--quick] [--threads 1]``.
"""

from __future__ import annotations

import os
from functools import partial

import torch
from _common import (
    base_parser,
    load_average_since,
    parse_args,
    print_table,
    save_results,
    time_call,
)

from torch_it2pf.clustering import fcm_membership
from torch_it2pf.filtering import (
    DerivativeFilter,
    UnscentedKalmanFilter,
    constant_acceleration_model,
)
from torch_it2pf.optim import RLSDFF, global_regressor, split_global

F64 = torch.float64


def rls_inputs(n: int, n_rules: int, n_features: int, n_outputs: int, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    z = torch.randn(n, n_features, generator=gen, dtype=F64)
    y = torch.randn(n, n_outputs, generator=gen, dtype=F64)
    w = torch.softmax(torch.randn(n, n_rules, generator=gen, dtype=F64), dim=-1)
    return z, y, w


def rls_rows(rule_counts, feature_sizes, n, repeats):
    rows = []
    for beta_star, n_rules, n_features in (
        (b, l, d) for b in (1.0, 0.0) for l in rule_counts for d in feature_sizes
    ):
        z, y, w = rls_inputs(n, n_rules, n_features, 3)
        module = RLSDFF(n_rules, n_features, 3, beta_star=beta_star)

        def run(module=module, z=z, y=y, w=w):
            with torch.no_grad():
                module.fit(z, y, w)

        timing = time_call(run, repeats=repeats, warmup=2)  # TorchScript profiles twice
        rows.append(
            {
                "beta_star": beta_star,
                "rules": n_rules,
                "features": n_features,
                "samples": n,
                "steps_per_s": n / timing["median_s"],
                "us_per_step": 1e6 * timing["median_s"] / n,
                **timing,
            }
        )
    return rows


def rls_grad_rows(feature_sizes, n, repeats):
    rows = []
    for n_features in feature_sizes:
        z, y, w = rls_inputs(n, 4, n_features, 3)
        module = RLSDFF(4, n_features, 3)

        def run(module=module, z=z, y=y, w=w):
            state = module.fit(z, y, w)
            (state.H.square().sum() + state.P.diagonal(0, -2, -1).sum()).backward()

        timing = time_call(run, repeats=repeats, warmup=2)
        rows.append(
            {
                "rules": 4,
                "features": n_features,
                "samples": n,
                "steps_per_s": n / timing["median_s"],
                **timing,
            }
        )
    return rows


def ukf_rows(batch_sizes, steps, repeats):
    model = constant_acceleration_model(0.01, 3, process_noise=1000.0, measurement_noise=0.05)
    ukf = UnscentedKalmanFilter(
        model.fx, model.hx, model.process_noise, model.measurement_noise, alpha=1.0
    )
    rows = []
    for batch in batch_sizes:
        gen = torch.Generator().manual_seed(batch)
        zs = torch.randn(batch, steps, 3, generator=gen, dtype=F64).cumsum(1) * 0.05
        mean0 = torch.zeros(batch, 9, dtype=F64)
        cov0 = torch.eye(9, dtype=F64)
        timing = time_call(lambda zs=zs, m=mean0, c=cov0: ukf.filter(zs, m, c), repeats=repeats)
        rows.append(
            {
                "batch": batch,
                "steps": steps,
                "steps_per_s": steps / timing["median_s"],
                "samples_per_s": batch * steps / timing["median_s"],
                **timing,
            }
        )
    return rows


def derivative_filter_rows(batch_sizes, steps, repeats):
    eager = DerivativeFilter(0.01)
    scripted = torch.jit.script(eager)
    rows = []
    for batch in batch_sizes:
        gen = torch.Generator().manual_seed(batch)
        xs = torch.randn(steps, batch, 3, generator=gen, dtype=F64).cumsum(0) * 0.05
        for name, module in (("eager", eager), ("script", scripted)):

            def run(module=module, xs=xs):
                with torch.no_grad():
                    mean, cov = module.init_state(xs[0])
                    for t in range(1, xs.shape[0]):
                        _, _, _, mean, cov = module.step(xs[t], mean, cov)

            timing = time_call(run, repeats=repeats, warmup=3)
            rows.append(
                {
                    "mode": name,
                    "batch": batch,
                    "steps": steps,
                    "steps_per_s": (steps - 1) / timing["median_s"],
                    "us_per_step": 1e6 * timing["median_s"] / (steps - 1),
                    **timing,
                }
            )
    return rows


def takagi_sugeno_data(n: int, n_features: int, seed: int = 0):
    """Inputs u (n, 3), grades (n, 4), regressors Z (n, D) and noisy blended targets (n, 3)."""
    gen = torch.Generator().manual_seed(seed)
    u = torch.randn(n, 3, generator=gen, dtype=F64)
    centres = 1.5 * torch.randn(4, 3, generator=gen, dtype=F64)
    grades = fcm_membership(u, centres, 2.0)
    proj = torch.randn(3, n_features - 1, generator=gen, dtype=F64)
    z = torch.cat([torch.cos(u @ proj), torch.ones(n, 1, dtype=F64)], dim=-1)
    truth = torch.randn(4, 3, n_features, generator=gen, dtype=F64)
    y = torch.einsum("nj,jpd,nd->np", grades, truth, z)
    return grades, z, y + 0.05 * torch.randn(n, 3, generator=gen, dtype=F64)


def local_global_rows(feature_sizes, n_train, n_test, repeats):
    rows = []
    for n_features in feature_sizes:
        grades, z, y = takagi_sugeno_data(n_train + n_test, n_features)
        train, test = slice(0, n_train), slice(n_train, None)
        phi = global_regressor(z, grades)
        fits = {
            "local": partial(RLSDFF(4, n_features, 3).fit, z[train], y[train], grades[train]),
            "global": partial(
                RLSDFF(1, 4 * n_features, 3).fit,
                phi[train],
                y[train],
                torch.ones(n_train, 1, dtype=F64),
            ),
        }
        with torch.no_grad():
            for name, fit in fits.items():
                timing = time_call(fit, repeats=repeats, warmup=2)
                h = fit().H
                h_rules = h if name == "local" else split_global(h, 4)
                pred = torch.einsum("nj,jpd,nd->np", grades[test], h_rules, z[test])
                rmse = float((pred - y[test]).square().mean().sqrt())
                rows.append(
                    {
                        "variant": name,
                        "features": n_features,
                        "test_rmse": rmse,
                        "target_std": float(y[test].std()),
                        "steps_per_s": n_train / timing["median_s"],
                        **timing,
                    }
                )
    return rows


def main() -> None:
    args = parse_args(base_parser(__doc__.splitlines()[0]))
    if args.quick:
        rule_counts, feature_sizes, rls_n, grad_n = (1, 4), (10, 28), 200, 50
        batch_sizes, ukf_steps, filt_steps, repeats = (1, 16), 20, 50, 2
        compare_sizes, n_train, n_test = (10,), 300, 100
    else:
        rule_counts, feature_sizes, rls_n, grad_n = (1, 2, 4, 8, 16), (10, 28, 49, 100), 2000, 300
        batch_sizes, ukf_steps, filt_steps, repeats = (1, 16, 256, 4096), 200, 1000, 5
        compare_sizes, n_train, n_test = (10, 28), 4000, 1000

    load_start = os.getloadavg()[0]
    rls = rls_rows(rule_counts, feature_sizes, rls_n, repeats)
    print("RLS-DFF fit (no autograd), p = 3, float64; beta* = 0: the least-squares form")
    print_table(
        rls,
        [
            ("beta_star", "beta*", "g"),
            ("rules", "l", "d"),
            ("features", "D", "d"),
            ("steps_per_s", "steps/s", ".4g"),
            ("us_per_step", "us/step", ".3g"),
        ],
    )
    grad = rls_grad_rows((28, 49), grad_n, repeats)
    print("\nRLS-DFF fit + backward to beta0, beta*, delta, l = 4, p = 3")
    print_table(
        grad, [("features", "D", "d"), ("samples", "N", "d"), ("steps_per_s", "steps/s", ".4g")]
    )
    ukf = ukf_rows(batch_sizes, ukf_steps, repeats)
    print("\nUKF filter, constant-acceleration model, s = 9, m = 3, float64")
    print_table(
        ukf,
        [
            ("batch", "B", "d"),
            ("steps_per_s", "steps/s", ".4g"),
            ("samples_per_s", "sequence-samples/s", ".4g"),
        ],
    )
    filt = derivative_filter_rows(batch_sizes, filt_steps, repeats)
    print("\nDerivativeFilter.step, n = 3, float64")
    print_table(
        filt,
        [
            ("mode", "mode", "s"),
            ("batch", "B", "d"),
            ("steps_per_s", "steps/s", ".4g"),
            ("us_per_step", "us/step", ".3g"),
        ],
    )

    compare = local_global_rows(compare_sizes, n_train, n_test, repeats)
    print(f"\nLocal vs global RLS-DFF, synthetic TS system, l = 4, p = 3, N = {n_train} + {n_test}")
    print_table(
        compare,
        [
            ("variant", "variant", "s"),
            ("features", "D", "d"),
            ("test_rmse", "test RMSE", ".4f"),
            ("target_std", "target std", ".3f"),
            ("steps_per_s", "steps/s", ".4g"),
        ],
    )

    load_average_since(load_start, ": timings on a busy machine are slower")

    save_results(
        args,
        "estimation",
        {
            "rls_dff": rls,
            "rls_dff_grad": grad,
            "ukf": ukf,
            "derivative_filter": filt,
        },
    )


if __name__ == "__main__":
    main()
