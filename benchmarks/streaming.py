"""Streaming latency and throughput of the exported (TorchScript) predictors against eager.

Every registry model is fitted on 4 episodes (4000 samples) of the synthetic coupled-limb data
with the configs of ``benchmarks/model.py``, exported with :func:`torch_it2pf.export.export_model`
and loaded back with ``torch.jit.load``, as a deployment would. Sections:

* the headline: the batch-1 step of the exported network and GP-IT2PFL side by side in one
  process, GP-IT2PFL as TorchScript (plain and frozen; ``export_model``'s default, the low-rank
  GP variance where it passes its check, and exact with ``low_rank=False``), as a
  ``torch.export`` program and (full runs, with a C++ compiler) its AOTInductor package, each
  exact and low-rank (the rank and the largest difference from the exact export printed);
* latency of one step at batch 1 (the 1 kHz haptic-loop case), median and p99 over a held-out
  episode: eager ``model.step`` (with its input validation), the exported ``step`` and the
  exported ``step`` after ``torch.jit.freeze``, measured in alternating blocks of 20 calls so that
  the load drift of a shared machine hits all three alike; everything runs under
  ``torch.inference_mode()``;
* where the exported GP-IT2PFL step spends its time (its scripted sub-methods timed alone), and
  what the export's rewrites save: the membership evaluated as ``GPMembership.posterior`` does
  (observations rescaled per call) and the step with the library's sort-based type reducer
  instead of vertex enumeration;
* the exported step at 1 and at 2 threads (why ``torch.set_num_threads(1)`` is the advice);
* throughput of the exported ``forward`` on ``(B, T)`` sequences (T = 50, fewer above B = 1310
  so that a call stays near 65536 samples) and of ``step`` on ``B`` streams, B = 1 .. 4096, in
  samples per second.

Runs single-threaded unless ``--threads`` says otherwise.

Run: ``python benchmarks/streaming.py [--quick] [--threads N]``.
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import torch
from _common import (
    base_parser,
    load_average_since,
    parse_args,
    print_table,
    save_results,
    time_call,
)
from model import bench_model, benchmark_data

from torch_it2pf.clustering import fcm_membership
from torch_it2pf.clustering.grade import fcm_grades_from_exponent
from torch_it2pf.export import build_predictor, export_model
from torch_it2pf.export.exported_program import (
    export_package,
    export_program,
    load_package,
    load_program,
)
from torch_it2pf.linalg import rbf_kernel
from torch_it2pf.models._vertex_reduction import reduce_vertices
from torch_it2pf.registry import MODEL_NAMES


def stepper(step, x: torch.Tensor, state):
    """A call that advances ``step(x_t, state) -> (y, state)`` by one row of ``x`` (cycled)."""
    index = 0

    def one_step():
        nonlocal state, index
        _, state = step(x[index % x.shape[0]].unsqueeze(0), state)
        index += 1

    return one_step


def interleaved(
    calls: dict, repeats: int, warmup: int, block: int = 20, before: dict | None = None
) -> dict[str, dict[str, float]]:
    """Per-call timings of several calls measured in alternating blocks of ``block`` calls.

    On a shared machine the load drifts during a run; alternating keeps every variant under the
    same drift, so their ratios mean something. ``before[name]()`` runs untimed before each of
    that call's blocks (e.g. to set the thread count). The statistics are those of
    ``_common.time_call`` (the warm-up also lets TorchScript's profiling executor specialise).
    """
    samples: dict[str, list[float]] = {name: [] for name in calls}
    for name, call in calls.items():
        (before or {}).get(name, lambda: None)()
        for _ in range(warmup):
            call()
    while min(len(v) for v in samples.values()) < repeats:
        for name, call in calls.items():
            (before or {}).get(name, lambda: None)()
            for _ in range(min(block, repeats - len(samples[name]))):
                start = time.perf_counter()
                call()
                samples[name].append(time.perf_counter() - start)
    out = {}
    for name, values in samples.items():
        ordered = sorted(values)
        rank = max(0, min(len(ordered) - 1, -(-99 * len(ordered) // 100) - 1))
        out[name] = {
            "median_s": statistics.median(ordered),
            "p99_s": ordered[rank],
            "min_s": ordered[0],
            "max_s": ordered[-1],
            "repeats": len(ordered),
        }
    return out


def latency_rows(models, exported, frozen, x, repeats, warmup):
    rows = []
    for name, model in models.items():
        calls = {"eager": stepper(model.step, x, model.init_state(1))}
        for label, module in (("script", exported[name]), ("frozen", frozen[name])):
            calls[label] = stepper(module.step, x, module.init_state(1))
        with torch.inference_mode():
            timings = interleaved(calls, repeats, warmup)
        row = {"model": name}
        for label, timing in timings.items():
            row[f"{label}_median_us"] = 1e6 * timing["median_s"]
            row[f"{label}_p99_us"] = 1e6 * timing["p99_s"]
            row[label] = timing
        row["speedup"] = row["eager_median_us"] / row["script_median_us"]
        rows.append(row)
    return rows


def _eager_way_firing(
    z: torch.Tensor,
    centers: torch.Tensor,
    chi: float,
    train_x: torch.Tensor,
    chol: torch.Tensor,
    weights: torch.Tensor,
    outputscale: torch.Tensor,
    lengthscale: torch.Tensor,
    alpha: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """LMF/UMF computed as ``GPMembership.forward`` does, scripted: the library kernel (which
    rescales the observations on every call), a weighted sum and a triangular solve
    (:func:`~torch_it2pf.membership.posterior.rbf_posterior` itself does not script: it calls
    ``torch.finfo``)."""
    k_star = rbf_kernel(train_x, z, lengthscale, outputscale)  # (l, m, B)
    mean = fcm_membership(z, centers, chi) + (weights.unsqueeze(-1) * k_star).sum(-2).T
    v = torch.linalg.solve_triangular(chol, k_star, upper=False)
    std = (outputscale.unsqueeze(-1) - (v * v).sum(-2)).clamp_min(1e-300).sqrt().T
    return (mean - alpha * std).clamp(0.0, 1.0), (mean + alpha * std).clamp(0.0, 1.0)


def load_export(model, path: Path, **options):
    """``export_model(model, path, **options)`` loaded back, as a deployment loads it."""
    export_model(model, path, **options)
    return torch.jit.load(str(path))


def side_by_side_rows(modules: dict, x, repeats, warmup):
    """Batch-1 ``step`` of several exported modules interleaved in one process (one thread,
    inference mode): the headline comparison against the network. A ``torch.export`` program
    or AOTInductor package steps through its :class:`CompiledStep` (the TorchScript
    predictor's state layout)."""
    calls = {
        name: stepper(module.step, x, module.init_state(1)) for name, module in modules.items()
    }
    with torch.inference_mode():
        timings = interleaved(calls, repeats, warmup)
    return [
        {"module": name, "median_us": 1e6 * t["median_s"], "p99_us": 1e6 * t["p99_s"], **t}
        for name, t in timings.items()
    ]


def breakdown_rows(model, module, low_rank, x, repeats, warmup):
    """Median time of the exported GP-IT2PFL step and of its stages, at batch 1: ``module``
    the exact export, ``low_rank`` the default (low-rank variance) one.

    Stages are the inference core's scripted methods timed alone on the state of a running
    stream: filter (eq 7), regressor and rule outputs (eq 11), membership (FCM eq 6, GP bounds
    eq 18-19), type reduction (eq 21-22); "rows" is everything after the filter (the three
    middle stages, the output saturation and scaling; called alone it also rescales the
    interval ends and the rule outputs, which the scripted ``step`` drops)."""
    x_t = x[:1]
    state = module.init_state(1)
    for row in x[:20]:
        _, state = module.step(row.unsqueeze(0), state)
    core = module.core
    kin = state[0]
    pos = kin[..., 0]
    grades = torch.jit.script(fcm_grades_from_exponent)
    vertices = torch.jit.script(reduce_vertices)
    with torch.inference_mode():
        prior = grades(pos, core.centers, core.fcm_exponent)
        lower, upper = core.gp(pos, prior)
        rules = core._rules(kin)
    parts = {
        "step (all), exact": lambda: module.step(x_t, state),
        "input checks": lambda: module._check_step(x_t, state),
        "filter: z-score + derivative filter step (eq 7)": lambda: core.advance(x_t, state),
        "rows: regressor .. output scaling": lambda: core._rows(kin),
        "regressor + rule outputs (eq 11)": lambda: core._rules(kin),
        "membership: FCM grade (eq 6)": lambda: grades(pos, core.centers, core.fcm_exponent),
        "membership: GP bounds (eq 18-19), exact": lambda: core.gp(pos, prior),
        "membership: GP bounds, low-rank variance": lambda: low_rank.core.gp(pos, prior),
        "type reduction by vertices (eq 21-22)": lambda: vertices(
            rules, lower.unsqueeze(-2), upper.unsqueeze(-2), core.vertices
        ),
        "step (all), low-rank variance (the default export)": lambda: low_rank.step(x_t, state),
        "rows, low-rank variance": lambda: low_rank.core._rows(kin),
    }
    gp = model.membership
    eager_way = torch.jit.script(_eager_way_firing)
    parts["membership as GPMembership computes it"] = lambda: eager_way(
        pos,
        gp.centers,
        float(gp.chi),
        gp.train_x,
        gp.chol,
        gp.weights,
        gp.outputscale.detach(),
        gp.lengthscale.detach(),
        float(gp.alpha),
    )
    library = build_predictor(model)
    library.core.vertex_reduction = False
    library_module = torch.jit.script(library)
    parts["step with the library's sort-based type reducer"] = lambda: library_module.step(
        x_t, state
    )
    with torch.inference_mode():
        timings = interleaved(parts, repeats, warmup)
    return [{"part": label, "median_us": 1e6 * t["median_s"], **t} for label, t in timings.items()]


def low_rank_accuracy(model, exported, low_rank, x) -> dict[str, float]:
    """Largest difference of the low-rank export from the exact one on a held-out episode and
    on inputs three training standard deviations wide (outside the data)."""
    generator = torch.Generator().manual_seed(0)
    wide = (
        3.0 * torch.randn(x.shape, generator=generator, dtype=x.dtype) * model.input_scaler.std
        + model.input_scaler.mean
    )
    out = {}
    with torch.inference_mode():
        for label, inputs in (("held_out", x), ("wide", wide)):
            exact = exported.forward_details(inputs.unsqueeze(0))
            approx = low_rank.forward_details(inputs.unsqueeze(0))
            out[f"{label}_max_abs_y"] = float((exact[0] - approx[0]).abs().max())
            out[f"{label}_max_abs_bounds"] = max(
                float((exact[k] - approx[k]).abs().max()) for k in (3, 4)
            )
    return out


def thread_rows(module, x, repeats, warmup):
    before = torch.get_num_threads()
    calls = {threads: stepper(module.step, x, module.init_state(1)) for threads in (1, 2)}
    setup = {threads: (lambda t=threads: torch.set_num_threads(t)) for threads in calls}
    with torch.inference_mode():
        timings = interleaved(calls, repeats, warmup, before=setup)
    torch.set_num_threads(before)
    return [
        {"threads": threads, "median_us": 1e6 * t["median_s"], "p99_us": 1e6 * t["p99_s"], **t}
        for threads, t in timings.items()
    ]


def throughput_rows(exported, x, batches, max_steps, repeats, warmup):
    """Forward on ``(B, T)`` with ``T = min(max_steps, 2^16 / B)`` (at least 4), step on B."""
    rows = []
    for name, module in exported.items():
        for batch in batches:
            steps = min(max_steps, max(4, 65536 // batch))
            seqs = x[:steps].unsqueeze(0).expand(batch, -1, -1).contiguous()
            state = module.init_state(batch)
            with torch.inference_mode():
                forward = time_call(
                    lambda m=module, s=seqs: m(s), repeats=repeats, warmup=min(warmup, 3)
                )
                call = stepper(
                    lambda x_t, st, m=module, b=batch: m.step(x_t.expand(b, -1), st), x, state
                )
                step = time_call(call, repeats=max(repeats, 20), warmup=warmup)
            rows.append(
                {
                    "model": name,
                    "batch": batch,
                    "steps": steps,
                    "forward_samples_per_s": batch * steps / forward["median_s"],
                    "step_samples_per_s": batch / step["median_s"],
                    "forward": forward,
                    "step": step,
                }
            )
    return rows


def main() -> None:
    args = parse_args(base_parser(__doc__.splitlines()[0]), default_threads=1)
    n_train, repeats, warmup, batches, steps = (
        (1000, 20, 3, (1, 16), 10) if args.quick else (4000, 2000, 50, (1, 16, 256, 4096), 50)
    )
    load_start = os.getloadavg()[0]
    train, test = benchmark_data(n_train, 1)
    x = test.x
    models, exported, frozen = {}, {}, {}
    with tempfile.TemporaryDirectory() as folder:
        for name in MODEL_NAMES:
            models[name] = bench_model(name, args.quick).fit(
                train.x, train.y, train.dt, train.episode_index
            )
            export_model(models[name], Path(folder) / f"{name}.pt")
            export_model(models[name], Path(folder) / f"{name}-frozen.pt", freeze=True)
            exported[name] = torch.jit.load(str(Path(folder) / f"{name}.pt"))
            frozen[name] = torch.jit.load(str(Path(folder) / f"{name}-frozen.pt"))
        fuzzy = models["gp_it2pfl"]
        exact, exact_frozen = (
            load_export(fuzzy, Path(folder) / f"exact{k}.pt", freeze=k == 1, low_rank=False)
            for k in (0, 1)
        )
        # the default export's rank; m when the low rank did not pay (the exact solve stays)
        rank = int(exported["gp_it2pfl"].core.gp.basis.shape[-1]) or int(
            fuzzy.membership.chol.shape[-1]
        )
        programs = {}
        for label, low_rank in ((" exact", False), (f" low-rank (r={rank})", True)):
            path = Path(folder) / f"program{len(programs)}.pt2"
            export_program(fuzzy, path, low_rank=low_rank)
            programs[f"gp_it2pfl{label} torch.export"] = load_program(path)
            if not args.quick and shutil.which("c++"):  # AOTInductor: seconds to a minute each
                package = Path(folder) / f"aoti{len(programs)}.pt2"
                export_package(fuzzy, package, low_rank=low_rank)
                programs[f"gp_it2pfl{label} AOTInductor"] = load_package(package)
    side = side_by_side_rows(
        {
            "neural_network script": exported["neural_network"],
            "neural_network frozen": frozen["neural_network"],
            f"gp_it2pfl script (default: low-rank, r={rank})": exported["gp_it2pfl"],
            f"gp_it2pfl frozen (default: low-rank, r={rank})": frozen["gp_it2pfl"],
            "gp_it2pfl script exact (low_rank=False)": exact,
            "gp_it2pfl frozen exact (low_rank=False)": exact_frozen,
            **programs,
        },
        x,
        repeats,
        warmup,
    )
    print(
        f"\nBatch-1 step side by side in one process, {torch.get_num_threads()} thread(s), "
        f"inference mode, {repeats} steps each (us)"
    )
    print_table(
        side, [("module", "module", "s"), ("median_us", "median", ".0f"), ("p99_us", "p99", ".0f")]
    )
    accuracy = {
        "rank": rank,
        "m": int(models["gp_it2pfl"].membership.chol.shape[-1]),
        **low_rank_accuracy(fuzzy, exact, exported["gp_it2pfl"], x),
    }
    print(
        f"\ndefault export's low-rank variance: rank {rank} of m = {accuracy['m']}; largest "
        "difference from "
        f"the exact export: held-out y {accuracy['held_out_max_abs_y']:.1e}, bounds "
        f"{accuracy['held_out_max_abs_bounds']:.1e}; wide inputs y "
        f"{accuracy['wide_max_abs_y']:.1e}, bounds {accuracy['wide_max_abs_bounds']:.1e}"
    )
    latency = latency_rows(models, exported, frozen, x, repeats, warmup)
    print(f"\nStep latency at batch 1 (us), {torch.get_num_threads()} thread(s), {repeats} steps")
    print_table(
        latency,
        [
            ("model", "model", "s"),
            *[
                (f"{v}_{q}_us", f"{v} {q}", ".0f")
                for v in ("eager", "script", "frozen")
                for q in ("median", "p99")
            ],
            ("speedup", "eager/script", ".1f"),
        ],
    )
    breakdown = breakdown_rows(fuzzy, exact, exported["gp_it2pfl"], x, repeats, warmup)
    print("\nExported GP-IT2PFL step at batch 1, by stage (median us)")
    print_table(breakdown, [("part", "part", "s"), ("median_us", "median us", ".0f")])
    threads = thread_rows(exported["gp_it2pfl"], x, repeats, warmup)
    print("\nExported GP-IT2PFL step at batch 1 against torch threads")
    print_table(
        threads,
        [
            ("threads", "threads", "d"),
            ("median_us", "median us", ".0f"),
            ("p99_us", "p99 us", ".0f"),
        ],
    )
    throughput = throughput_rows(exported, x, batches, steps, 3 if args.quick else 5, warmup)
    print("\nExported throughput (samples/s): forward on (B, T) sequences, step on B streams")
    print_table(
        throughput,
        [
            ("model", "model", "s"),
            ("batch", "B", "d"),
            ("steps", "T", "d"),
            ("forward_samples_per_s", "forward", ".3g"),
            ("step_samples_per_s", "step", ".3g"),
        ],
    )
    load = load_average_since(load_start)
    save_results(
        args,
        "streaming",
        {
            "n_train": n_train,
            "load_average": load,
            "side_by_side": side,
            "low_rank": accuracy,
            "latency": latency,
            "gp_it2pfl_breakdown": breakdown,
            "threads": threads,
            "throughput": throughput,
        },
    )


if __name__ == "__main__":
    main()
