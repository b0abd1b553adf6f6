"""Helpers shared by the benchmark scripts: timing, environment, tables and JSON results.

Import it from a script in ``benchmarks/`` with ``from _common import ...`` (running
``python benchmarks/<name>.py`` puts this folder on ``sys.path``). Running this file does nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path

import torch

__all__ = [
    "RESULTS_DIR",
    "base_parser",
    "environment",
    "load_average_since",
    "parse_args",
    "print_table",
    "time_call",
    "write_json",
]

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def time_call(fn: Callable[[], object], *, repeats: int = 5, warmup: int = 1) -> dict[str, float]:
    """Times ``fn()`` ``repeats`` times after ``warmup`` untimed calls.

    Returns:
        ``median_s``, ``p99_s`` (nearest-rank 99th percentile), ``min_s``, ``max_s`` in seconds and
        ``repeats``.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    ordered = sorted(samples)
    rank = max(0, min(len(ordered) - 1, -(-99 * len(ordered) // 100) - 1))
    return {
        "median_s": statistics.median(ordered),
        "p99_s": ordered[rank],
        "min_s": ordered[0],
        "max_s": ordered[-1],
        "repeats": repeats,
    }


def environment() -> dict[str, object]:
    """Versions and machine facts that a timing depends on (the load average shows how busy a
    shared machine was)."""
    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "platform": platform.platform(),
        "load_average_1_5_15_min": list(os.getloadavg()),
        "timestamp_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def print_table(rows: Sequence[dict[str, object]], columns: Sequence[tuple[str, str, str]]) -> None:
    """Prints ``rows`` as an aligned text table.

    Args:
        rows: one dict per row.
        columns: ``(key, header, format_spec)`` per column, e.g. ``("rate", "samples/s", ".3g")``;
            a missing or None value prints as ``-``.
    """
    cells = [[header for _, header, _ in columns]]
    for row in rows:
        cells.append(
            ["-" if row.get(key) is None else format(row[key], spec) for key, _, spec in columns]
        )
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    for index, line in enumerate(cells):
        print("  ".join(cell.rjust(width) for cell, width in zip(line, widths, strict=True)))
        if index == 0:
            print("  ".join("-" * width for width in widths))


def save_results(args: argparse.Namespace, name: str, payload: dict[str, object]) -> Path | None:
    """Writes ``payload`` (after ``quick``) with :func:`write_json` to ``--output``, else to
    ``results/NAME.json`` unless ``--quick``; prints where and returns the path (None: none)."""
    output = args.output or (None if args.quick else RESULTS_DIR / f"{name}.json")
    if output is None:
        return None
    path = write_json(output, {"quick": args.quick, **payload})
    print(f"\nwrote {path}")
    return path


def write_json(path: str | Path, payload: dict[str, object]) -> Path:
    """Writes ``payload`` plus an ``environment`` entry as indented JSON; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"environment": environment(), **payload}, indent=2) + "\n")
    return path


def base_parser(description: str) -> argparse.ArgumentParser:
    """Argument parser with the options every benchmark takes: ``--quick``, ``--threads``,
    ``--output``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="small sizes and few repeats (smoke test); writes JSON only with --output",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch.set_num_threads before timing (default: torch's choice)",
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=None,
        help="JSON path (default: benchmarks/results/<name>.json for full runs)",
    )
    return parser


def parse_args(
    parser: argparse.ArgumentParser, default_threads: int | None = None
) -> argparse.Namespace:
    """Parses the command line and applies ``--threads`` (else ``default_threads``, else torch's
    choice) with ``torch.set_num_threads``."""
    args = parser.parse_args()
    threads = args.threads if args.threads is not None else default_threads
    if threads is not None:
        torch.set_num_threads(threads)
    return args


def load_average_since(start_1min: float, note: str = "") -> dict[str, float]:
    """Prints and returns ``{"start_1min", "end_1min"}``: the 1-minute load average when a run
    started (``os.getloadavg()[0]`` then) and now, how busy the shared machine was."""
    load = {"start_1min": start_1min, "end_1min": os.getloadavg()[0]}
    print(
        f"\nload average (1 min) {start_1min:.2f} -> {load['end_1min']:.2f} on "
        f"{os.cpu_count()} CPUs{note}"
    )
    return load
