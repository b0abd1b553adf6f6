"""Serial against Ray wall time: closed-loop assistance seeds and a cross-validation study.

* **Assistance experiment.** GP-IT2PFL (default config) fitted on the shipped ball dataset's
  training episodes as ``trainers/assist/experiment.json`` does, then the closed loop with the
  safety layer on ``--seeds`` fresh seeds: :func:`torch_it2pf.assist.experiment.closed_loop`
  serially (``--ray.off``) and as Ray tasks on a local Ray with every core.
* **Cross-validation.** Leave-one-episode-out on the shipped peg-transfer dataset for two
  candidates (GP-IT2PFL with 4 and 8 rules): every (candidate, fold) a task.

Both runs must give the same numbers (checked, printed); the Ray time includes shipping the
model and data to the workers but not starting Ray and its workers (timed separately, once per
process, as it is once per study). One torch thread per task.

Run: ``python benchmarks/parallel.py [--quick] [--seeds N]``.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from _common import (
    base_parser,
    load_average_since,
    parse_args,
    print_table,
    save_results,
)

from torch_it2pf.assist.experiment import closed_loop
from torch_it2pf.assist.experiment_config import ExperimentConfig, TaskData
from torch_it2pf.assist.fitting import fit_task_model, load_task_episodes, task_columns
from torch_it2pf.parallel import RayConfig, parallel_map
from torch_it2pf.training.cross_validation import run_cross_validation

ROOT = Path(__file__).resolve().parents[1]


def _warm(value: int) -> int:
    """Imports what the tasks import, so that the timed runs do not pay it."""
    import torch_it2pf.assist.experiment  # noqa: F401
    import torch_it2pf.training.cross_validation  # noqa: F401

    return value


def timed(call) -> tuple[float, object]:
    start = time.perf_counter()
    out = call()
    return time.perf_counter() - start, out


def assistance_row(seeds: int, quick: bool, ray: RayConfig) -> dict:
    model_config = {"n_rules": 2, "gp_observations": 32, "gp_iterations": 5} if quick else {}
    cfg = ExperimentConfig(
        tasks={"ball": TaskData(str(ROOT / "datasets" / "hand_foot_ball"), 0, (0, 1), (2,))},
        seeds=tuple(range(1000, 1000 + seeds)),
        models={"gp_it2pfl": model_config},
    )
    episodes = load_task_episodes(cfg, "ball")
    model = fit_task_model(
        "gp_it2pfl", model_config, cfg.tasks["ball"], task_columns(cfg, "ball"), episodes
    )
    serial_s, serial = timed(lambda: closed_loop(cfg, "ball", model, True, ray=RayConfig(off=True)))
    ray_s, remote = timed(lambda: closed_loop(cfg, "ball", model, True, ray=ray))
    return {
        "study": f"assistance closed loop, {seeds} seeds",
        "serial_s": serial_s,
        "ray_s": ray_s,
        "speedup": serial_s / ray_s,
        "equal": json.dumps(serial, sort_keys=True) == json.dumps(remote, sort_keys=True),
    }


def cross_validation_row(quick: bool, ray: RayConfig) -> dict:
    small = {"gp_observations": 32, "gp_iterations": 5} if quick else {}
    recipe = {
        "experiment": "benchmark",
        "input": "observation.leader_ee[x,y,z]",
        "output": "observation.follower_ee",
        "tasks": {"Peg": {"root": str(ROOT / "datasets" / "peg_transfer")}},
        "models": {
            "GP-IT2PFL l=4": {"name": "gp_it2pfl", "n_rules": 4, **small},
            "GP-IT2PFL l=8": {"name": "gp_it2pfl", "n_rules": 8, **small},
        },
    }
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "recipe.json"
        path.write_text(json.dumps(recipe))
        quiet = lambda _: None  # noqa: E731
        serial_s, serial = timed(
            lambda: run_cross_validation(
                path, Path(folder) / "serial", log=quiet, ray=RayConfig(off=True)
            )
        )
        ray_s, remote = timed(
            lambda: run_cross_validation(path, Path(folder) / "ray", log=quiet, ray=ray)
        )
    folds = sum(len(c["folds"]) for c in serial["Peg"]["candidates"].values())
    return {
        "study": f"cross-validation, 2 candidates, {folds} folds",
        "serial_s": serial_s,
        "ray_s": ray_s,
        "speedup": serial_s / ray_s,
        "equal": json.dumps(serial, sort_keys=True) == json.dumps(remote, sort_keys=True),
    }


def main() -> None:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument(
        "--seeds", type=int, default=None, help="closed-loop seeds (default 8; 2 with --quick)"
    )
    args = parse_args(parser, default_threads=1)
    load_start = os.getloadavg()[0]
    ray = RayConfig(num_cpus=os.cpu_count())
    # starts the local Ray and its workers
    start_s, _ = timed(lambda: parallel_map(_warm, list(range(os.cpu_count())), ray))
    rows = [
        assistance_row(args.seeds or (2 if args.quick else 8), args.quick, ray),
        cross_validation_row(args.quick, ray),
    ]
    print(
        f"\nSerial against Ray on {os.cpu_count()} CPUs (Ray and its workers started in "
        f"{start_s:.1f} s, not counted)"
    )
    print_table(
        rows,
        [
            ("study", "study", "s"),
            ("serial_s", "serial s", ".1f"),
            ("ray_s", "Ray s", ".1f"),
            ("speedup", "speed-up", ".2f"),
            ("equal", "same numbers", ""),
        ],
    )
    load = load_average_since(load_start)
    try:
        import ray as ray_module

        ray_module.shutdown()
    except ImportError:
        pass
    save_results(args, "parallel", {"ray_start_s": start_s, "rows": rows, "load_average": load})


if __name__ == "__main__":
    main()
