"""Memory of every registry model: peak resident memory of a fit against N, checkpoint and
TorchScript file sizes, and the peak of one gradient-tuning step (unrolled RLS) against the
number of unrolled samples.

Each measurement runs in a fresh Python process (one per model and N), so that one fit's
allocator cache does not hide the next one's: the child builds the synthetic coupled-limb data of
``benchmarks/model.py`` (same configs), runs a warm-up fit on 300 samples (loading kernels and
one-time buffers is not the fit's cost), returns freed heap to the system (``malloc_trim``),
resets the kernel's peak resident set size to the current one (``/proc/self/clear_refs``,
Linux), runs the job and reads the peak (``VmHWM``); the difference is the extra memory the job
needed at its peak. The child runs with a fixed glibc mmap threshold so that freed tensors leave
the resident set (else the numbers depend on what was freed before). The
file sizes come from ``model.save`` and :func:`torch_it2pf.export.export_model` after the
smallest fit. The tuning rows time nothing: they fit GP-IT2PFL on 4000 samples and take one
``tuning_objective(...).backward()`` over ``max_fit_samples`` unrolled RLS steps (the graph is
what grows).

Linux only (``/proc/self/status``). Run: ``python benchmarks/memory.py [--quick] [--threads 1]``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from _common import base_parser, parse_args, print_table, save_results

from torch_it2pf.registry import MODEL_NAMES

HERE = Path(__file__).resolve().parent

CHILD = """
import ctypes, json, os, sys, tempfile
import torch
sys.path.insert(0, {here!r})
from model import bench_model, benchmark_data

def status_mb(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"/proc/self/status has no {{key}}")

def start():  # resets the peak (VmHWM) to the current resident set; returns the current MB
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)  # freed heap back to the system first (glibc)
    except (OSError, AttributeError):
        out["malloc_trim"] = False
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:  # no reset here: the peak then also counts what came before
        out["peak_reset"] = False
    return status_mb("VmRSS")

job = json.loads(sys.argv[1])
if job["threads"] is not None:
    torch.set_num_threads(job["threads"])
train, _ = benchmark_data(job["n"], 1)
x, y, e = train.x[:job["n"]], train.y[:job["n"]], train.episode_index[:job["n"]]
# warm-up on 300 samples: loads kernels and one-time buffers, which are not the fit's own cost
bench_model(job["model"], job["quick"]).fit(x[:300], y[:300], train.dt, e[:300])
model = bench_model(job["model"], job["quick"])
out = {{"peak_reset": True}}
out["baseline_mb"] = start()
if job["kind"] == "fit":
    model.fit(x, y, train.dt, e)
    out["peak_increase_mb"] = status_mb("VmHWM") - out["baseline_mb"]
    if job["file_sizes"]:
        from torch_it2pf.export import export_model
        with tempfile.TemporaryDirectory() as tmp:
            path = model.save(os.path.join(tmp, "checkpoint"))
            out["checkpoint_kb"] = sum(f.stat().st_size for f in path.iterdir()) / 1024.0
            export_model(model, os.path.join(tmp, "model.pt"))
            out["torchscript_kb"] = os.path.getsize(os.path.join(tmp, "model.pt")) / 1024.0
else:
    from torch_it2pf.training.tuning import tuning_data, tuning_objective, use_soft_reducer
    model.fit(x, y, train.dt, e)
    use_soft_reducer(model, 0.05)
    half = job["n"] // 2
    kin = model.features(x, train.dt, e)
    fit_kin = type(kin)(*(t[:half] for t in kin))
    val_kin = type(kin)(*(t[half:] for t in kin))
    warm = tuning_data(model, fit_kin, y[:half], val_kin, y[half:], 10)
    tuning_objective(model, warm).backward()
    data = tuning_data(model, fit_kin, y[:half], val_kin, y[half:], job["unrolled"])
    out["baseline_mb"] = start()
    tuning_objective(model, data).backward()
    out["peak_increase_mb"] = status_mb("VmHWM") - out["baseline_mb"]
print(json.dumps(out))
"""


def run_child(job: dict) -> dict:
    """Runs one measurement in a fresh process; returns its JSON result."""
    # A fixed mmap threshold: every large tensor is its own mapping, returned to the system when
    # freed, so the resident set tracks the live tensors (glibc otherwise raises the threshold
    # after frees and keeps freed blocks resident).
    env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "131072"}
    result = subprocess.run(
        [sys.executable, "-c", CHILD.format(here=str(HERE)), json.dumps(job)],
        capture_output=True,
        text=True,
        timeout=1800,
        env=env,
    )
    if result.returncode != 0:
        raise RuntimeError(f"memory child {job} failed:\n{result.stderr[-2000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    args = parse_args(base_parser(__doc__.split("\n")[0]))  # each child sets its own threads
    models = ("gp_it2pfl", "neural_network") if args.quick else MODEL_NAMES
    sizes = (1000,) if args.quick else (1000, 10000, 100000)
    unrolled = (100,) if args.quick else (250, 500, 1000, 2000)
    tune_n = 1000 if args.quick else 4000

    fit_rows = []
    for name in models:
        for n in sizes:
            job = {
                "kind": "fit",
                "model": name,
                "n": n,
                "quick": args.quick,
                "threads": args.threads,
                "file_sizes": n == sizes[0],
            }
            row = {"model": name, "N": n, **run_child(job)}
            fit_rows.append(row)
            print(f"  {name} N={n}: peak +{row['peak_increase_mb']:.0f} MB", flush=True)
    tune_rows = []
    for m in unrolled:
        job = {
            "kind": "tune",
            "model": "gp_it2pfl",
            "n": tune_n,
            "unrolled": m,
            "quick": args.quick,
            "threads": args.threads,
        }
        row = {"unrolled_samples": m, **run_child(job)}
        tune_rows.append(row)
        print(
            f"  tuning step, {m} unrolled samples: peak +{row['peak_increase_mb']:.0f} MB",
            flush=True,
        )

    print("\nPeak resident memory added by a fit (MB), synthetic coupled-limb data, n = p = 3")
    print_table(
        fit_rows,
        [
            ("model", "model", "s"),
            ("N", "N", "d"),
            ("peak_increase_mb", "fit peak +MB", ".0f"),
            ("baseline_mb", "baseline MB", ".0f"),
            ("checkpoint_kb", "checkpoint KiB", ".0f"),
            ("torchscript_kb", "TorchScript KiB", ".0f"),
        ],
    )
    print(
        f"\nOne gradient-tuning step of GP-IT2PFL (fit on {tune_n} samples, backward through "
        "the unrolled RLS)"
    )
    print_table(
        tune_rows,
        [("unrolled_samples", "unrolled samples", "d"), ("peak_increase_mb", "peak +MB", ".0f")],
    )
    save_results(args, "memory", {"fit": fit_rows, "tuning": tune_rows})


if __name__ == "__main__":
    main()
