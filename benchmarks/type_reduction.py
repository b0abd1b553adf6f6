"""Throughput of the type reducers (eq 21-22) against PyIT2FLS's KM and EKM on the same inputs.

For each dtype, rule count R and batch size N, every method of
:func:`torch_it2pf.type_reduction.karnik_mendel` (validation included) reduces an ``(N, R)`` batch
of random firing intervals; the figure is N / median time. PyIT2FLS (``KM_algorithm``,
``EKM_algorithm``) is pure Python per sample, so it is timed on the first ``min(N, subset)``
samples of the same batch (float64 NumPy, as it always computes) and reported per sample; each row
gives the ratio of our throughput to PyIT2FLS KM's, measured in the same run. The JSON also records
how often PyIT2FLS disagrees with our exact result by more than 1e-6 (its KM stops at an absolute
tolerance of 1e-6). Two extra sections: blocked vs one-pass evaluation of the exact core at the
largest N, and the latency of one control-loop tick (p = 3 outputs, R = 4 rules) through
``TypeReducer``, scripted and eager.

Run: ``python benchmarks/type_reduction.py [--quick] [--threads 1]``.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import torch
from _common import base_parser, parse_args, print_table, save_results, time_call
from pyit2fls.pyit2fls import EKM_algorithm, KM_algorithm

from torch_it2pf.type_reduction import TypeReducer, karnik_mendel, type_reduce

METHODS = ("km", "ekm", "exact", "soft")
TEMPERATURE = 1e-3


def make_inputs(n: int, n_rules: int, seed: int) -> tuple[torch.Tensor, ...]:
    """Rule outputs N(0, 1) and firing intervals ``0 <= lower <= upper``, all rules firing."""
    generator = torch.Generator().manual_seed(seed)
    y = torch.randn(n, n_rules, generator=generator, dtype=torch.float64)
    upper = 0.05 + 0.95 * torch.rand(n, n_rules, generator=generator, dtype=torch.float64)
    lower = upper * torch.rand(n, n_rules, generator=generator, dtype=torch.float64)
    return y, lower, upper


def time_pyit2fls(algorithm, y, lower, upper, repeats):
    """Per-call timing of a PyIT2FLS reducer over the samples; returns (timing, outputs)."""
    intervals = np.stack([y.numpy(), y.numpy(), lower.numpy(), upper.numpy()], axis=-1)
    outputs = np.zeros((len(intervals), 2))

    def run():
        for i, sample in enumerate(intervals):
            outputs[i] = algorithm(sample)

    for sample in intervals[:20]:  # warm-up without timing the whole subset twice
        algorithm(sample)
    return time_call(run, repeats=repeats, warmup=0), outputs


def disagreement(outputs, y_l, y_r):
    """Largest deviation from our exact result and the fraction of samples off by > 1e-6."""
    error = np.maximum(np.abs(outputs[:, 0] - y_l.numpy()), np.abs(outputs[:, 1] - y_r.numpy()))
    return float(error.max()), float((error > 1e-6).mean())


def throughput_rows(sizes, rule_counts, dtypes, repeats, subset, py_repeats):
    rows = []
    for n_rules in rule_counts:
        for n in sizes:
            y, lower, upper = make_inputs(n, n_rules, seed=n_rules * 1000 + n % 997)
            m = min(n, subset)
            exact_l, exact_r = karnik_mendel(y[:m], lower[:m], upper[:m])
            py = {}
            for name, algorithm in (("km", KM_algorithm), ("ekm", EKM_algorithm)):
                timing, outputs = time_pyit2fls(algorithm, y[:m], lower[:m], upper[:m], py_repeats)
                max_error, wrong = disagreement(outputs, exact_l, exact_r)
                py[name] = {
                    "samples_per_s": m / timing["median_s"],
                    "max_abs_error": max_error,
                    "fraction_off_by_1e-6": wrong,
                    "timing": timing,
                }
            for dtype in dtypes:
                args = [t.to(dtype) for t in (y, lower, upper)]
                for method in METHODS:
                    temperature = TEMPERATURE if method == "soft" else None
                    call = partial(karnik_mendel, *args, method=method, temperature=temperature)
                    timing = time_call(call, repeats=repeats if n < 1_000_000 else 3)
                    rate = n / timing["median_s"]
                    rows.append(
                        {
                            "dtype": str(dtype).removeprefix("torch."),
                            "R": n_rules,
                            "N": n,
                            "method": method,
                            "samples_per_s": rate,
                            "timing": timing,
                            "pyit2fls_subset": m,
                            "pyit2fls_km_samples_per_s": py["km"]["samples_per_s"],
                            "pyit2fls_ekm_samples_per_s": py["ekm"]["samples_per_s"],
                            "ratio_vs_pyit2fls_km": rate / py["km"]["samples_per_s"],
                            "ratio_vs_pyit2fls_ekm": rate / py["ekm"]["samples_per_s"],
                            "pyit2fls_km_fraction_off": py["km"]["fraction_off_by_1e-6"],
                            "pyit2fls_ekm_fraction_off": py["ekm"]["fraction_off_by_1e-6"],
                            "pyit2fls_km_max_abs_error": py["km"]["max_abs_error"],
                            "pyit2fls_ekm_max_abs_error": py["ekm"]["max_abs_error"],
                        }
                    )
                print(f"  done dtype={dtype} R={n_rules} N={n}", flush=True)
    return rows


def blocking_rows(n, rule_counts, repeats):
    rows = []
    for n_rules in rule_counts:
        y, lower, upper = make_inputs(n, n_rules, seed=7)
        for label, block in (("blocked (default)", 65536), ("one pass", 1 << 62)):
            call = partial(type_reduce, "exact", y, lower, upper, None, block_elements=block)
            timing = time_call(call, repeats=repeats)
            rows.append(
                {
                    "R": n_rules,
                    "N": n,
                    "variant": label,
                    "samples_per_s": n / timing["median_s"],
                    "timing": timing,
                }
            )
    return rows


def latency_rows(calls):
    y, lower, upper = (t.reshape(3, 4) for t in make_inputs(3, 4, seed=3))
    lower, upper = lower[:1], upper[:1]  # one firing interval per rule, shared by the 3 outputs
    rows = []
    for method in ("exact", "soft"):
        eager = TypeReducer(method, TEMPERATURE if method == "soft" else None).double()
        for mode, module in (("scripted", torch.jit.script(eager)), ("eager, validated", eager)):
            with torch.no_grad():
                timing = time_call(partial(module, y, lower, upper), repeats=calls, warmup=50)
            rows.append(
                {
                    "method": method,
                    "mode": mode,
                    "shape": "(3, 4)",
                    "median_us": 1e6 * timing["median_s"],
                    "p99_us": 1e6 * timing["p99_s"],
                    "timing": timing,
                }
            )
    return rows


def main() -> None:
    parser = base_parser(__doc__.splitlines()[0])
    args = parse_args(parser)
    if args.quick:
        sizes, repeats, subset, py_repeats, dtypes, calls = (
            (1000, 10_000),
            2,
            100,
            1,
            (torch.float64,),
            200,
        )
    else:
        sizes, repeats, subset, py_repeats, dtypes, calls = (
            (1000, 10_000, 100_000, 1_000_000),
            5,
            2000,
            3,
            (torch.float64, torch.float32),
            2000,
        )
    rule_counts = (4, 16)
    rows = throughput_rows(sizes, rule_counts, dtypes, repeats, subset, py_repeats)
    print_table(
        rows,
        [
            ("dtype", "dtype", "s"),
            ("R", "R", "d"),
            ("N", "N", "d"),
            ("method", "method", "s"),
            ("samples_per_s", "ours samples/s", ".3g"),
            ("pyit2fls_subset", "PyIT2FLS subset", "d"),
            ("pyit2fls_km_samples_per_s", "PyIT2FLS KM samples/s", ".3g"),
            ("pyit2fls_ekm_samples_per_s", "PyIT2FLS EKM samples/s", ".3g"),
            ("ratio_vs_pyit2fls_km", "ours/KM", ".1f"),
            ("ratio_vs_pyit2fls_ekm", "ours/EKM", ".1f"),
        ],
    )
    accuracy = [row for row in rows if row["method"] == "exact" and row["dtype"] == "float64"]
    print("\nPyIT2FLS agreement with our exact result (fraction of the subset off by > 1e-6):")
    print_table(
        accuracy,
        [
            ("R", "R", "d"),
            ("N", "N", "d"),
            ("pyit2fls_subset", "subset", "d"),
            ("pyit2fls_km_fraction_off", "KM off", ".3f"),
            ("pyit2fls_km_max_abs_error", "KM max err", ".2g"),
            ("pyit2fls_ekm_fraction_off", "EKM off", ".3f"),
            ("pyit2fls_ekm_max_abs_error", "EKM max err", ".2g"),
        ],
    )
    blocking = blocking_rows(sizes[-1], rule_counts, repeats)
    print(f"\nExact core, float64, N = {sizes[-1]}: blocked vs one pass")
    print_table(
        blocking,
        [("R", "R", "d"), ("variant", "variant", "s"), ("samples_per_s", "samples/s", ".3g")],
    )
    latency = latency_rows(calls)
    print(f"\nTypeReducer latency, one control-loop tick, float64, {calls} calls")
    print_table(
        latency,
        [
            ("method", "method", "s"),
            ("mode", "mode", "s"),
            ("shape", "y shape", "s"),
            ("median_us", "median us", ".1f"),
            ("p99_us", "p99 us", ".1f"),
        ],
    )
    save_results(
        args,
        "type_reduction",
        {
            "benchmark": "type_reduction",
            "soft_temperature": TEMPERATURE,
            "pyit2fls_note": (
                "PyIT2FLS times a Python loop over the first min(N, subset) samples "
                "of the float64 batch; its rate is per sample and is shared by the "
                "float32 rows of the same (R, N)"
            ),
            "throughput": rows,
            "blocking": blocking,
            "latency": latency,
        },
    )


if __name__ == "__main__":
    main()
