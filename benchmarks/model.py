"""Cost of every registry model: fit time against N, batch predict throughput, streaming latency.

Data: the synthetic coupled-limb benchmark
(:func:`torch_it2pf.synthetic.make_coupled_limb_benchmark`, n = p = 3, 1000-sample episodes,
dt = 0.01 s); a model fitted on the first N samples (N / 1000 whole episodes) is timed on:

* ``fit``: wall time of ``model.fit(x, y, dt, episode_index)`` for N = 1e3, 4e3, 1e4, 1e5 (one
  fit per size after an untimed warm-up fit: a fit lasts seconds, far above timer noise; the
  load average is recorded), and
  the least-squares slope of log(time) against log(N) over all sizes and over the two largest
  (the asymptotic growth: 1 = linear);
* ``predict``: eager ``model.predict`` on 10 held-out episodes (1e4 samples), samples/s (median);
* ``step``: eager ``model.step`` at batch 1 over a held-out episode, median and p99 latency.

Configs: the registry defaults, except the neural network (20 epochs, no validation split, so
its work is 20 passes over N samples whatever early stopping would do) and GP regression (exact
GP on a random subset of at most 500 samples, 50 Adam steps: its fit is O(m^3) in the subset and
flat in N beyond it; the registry default of 2000 points takes minutes per fit here).

Run: ``python benchmarks/model.py [--quick] [--threads 1] [--sizes 1000 4000 ...]``.
"""

from __future__ import annotations

import math
import os
import time

import torch
from _common import (
    base_parser,
    load_average_since,
    parse_args,
    print_table,
    save_results,
    time_call,
)

from torch_it2pf.registry import MODEL_NAMES, make_model
from torch_it2pf.synthetic import make_coupled_limb_benchmark

EPISODE = 1000
#: Config overrides of the benchmarked models (see the module docstring).
BENCH_CONFIGS: dict[str, dict] = {
    "neural_network": {"max_epochs": 20, "validation_fraction": 0.0, "progress": False},
    "gp_regression": {"max_train_points": 500, "training_iterations": 50, "progress": False},
}
QUICK_CONFIGS: dict[str, dict] = {
    **{
        name: {"gp_observations": 64, "gp_iterations": 10}
        for name in ("gp_it2pfl", "type1_pfl", "it2pfl_no_cross", "linear_tsk")
    },
    "neural_network": {"max_epochs": 2, "validation_fraction": 0.0, "progress": False},
    "gp_regression": {"max_train_points": 100, "training_iterations": 5, "progress": False},
}


def bench_model(name: str, quick: bool):
    """An unfitted model ``name`` with the benchmark's config."""
    return make_model(name, **(QUICK_CONFIGS if quick else BENCH_CONFIGS).get(name, {}))


def benchmark_data(n_train: int, n_test_episodes: int, seed: int = 0):
    """``(train, test)``: the first ``n_train`` samples and ``n_test_episodes`` held-out ones."""
    n_episodes = math.ceil(n_train / EPISODE) + n_test_episodes
    data = make_coupled_limb_benchmark(
        n_episodes=n_episodes, samples_per_episode=EPISODE, seed=seed
    )
    test = data.select(list(range(n_episodes - n_test_episodes, n_episodes)))
    return data.select(list(range(math.ceil(n_train / EPISODE)))), test


def loglog_slope(sizes: list[int], seconds: list[float]) -> float:
    """Least-squares slope of log(seconds) against log(size)."""
    xs, ys = [math.log(s) for s in sizes], [math.log(t) for t in seconds]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((a - mx) * (b - my) for a, b in zip(xs, ys, strict=True)) / sum(
        (a - mx) ** 2 for a in xs
    )


def step_latency(model, x: torch.Tensor, repeats: int, warmup: int) -> dict[str, float]:
    """Per-call timing of ``model.step`` at batch 1 over the rows of ``x`` (cycled)."""
    state, index = model.init_state(1), 0

    def one_step():
        nonlocal state, index
        _, state = model.step(x[index % x.shape[0]].unsqueeze(0), state)
        index += 1

    return time_call(one_step, repeats=repeats, warmup=warmup)


def main() -> None:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=None,
        help="training sizes N (default 1e3 4e3 1e4 1e5; quick 500 1000)",
    )
    args = parse_args(parser)
    sizes = args.sizes or ([500, 1000] if args.quick else [1000, 4000, 10_000, 100_000])
    n_test, step_repeats, warmup, predict_repeats = (
        (1, 20, 3, 2) if args.quick else (10, 500, 20, 5)
    )
    load_start = os.getloadavg()[0]
    train_all, test = benchmark_data(max(sizes), n_test)
    fits, speed = [], []
    for name in MODEL_NAMES:
        first = train_all.select([0])  # untimed: compiles the scripted loops, loads GPyTorch
        bench_model(name, args.quick).fit(first.x[:200], first.y[:200], first.dt)
        times = []
        for n in sizes:
            train = train_all.select(list(range(math.ceil(n / EPISODE))))
            x, y, episodes = train.x[:n], train.y[:n], train.episode_index[:n]
            model = bench_model(name, args.quick)
            start = time.perf_counter()
            model.fit(x, y, train.dt, episodes)
            times.append(time.perf_counter() - start)
            fits.append(
                {"model": name, "N": n, "fit_s": times[-1], "us_per_sample": 1e6 * times[-1] / n}
            )
            print(f"  {name} N={n}: fit {times[-1]:.2f} s", flush=True)
        predict = time_call(
            lambda m=model: m.predict(test.x, test.dt, test.episode_index), repeats=predict_repeats
        )
        step = step_latency(model, test.x[:EPISODE], step_repeats, warmup)
        speed.append(
            {
                "model": name,
                "fit_N": sizes[-1],
                "slope_all": loglog_slope(sizes, times) if len(sizes) > 1 else None,
                "slope_top": loglog_slope(sizes[-2:], times[-2:]) if len(sizes) > 1 else None,
                "predict_samples_per_s": test.x.shape[0] / predict["median_s"],
                "step_median_us": 1e6 * step["median_s"],
                "step_p99_us": 1e6 * step["p99_s"],
                "predict": predict,
                "step": step,
            }
        )

    print(
        f"\nFit time (s) against N, synthetic coupled-limb data, n = p = 3, "
        f"{torch.get_num_threads()} thread(s)"
    )
    table = [
        {
            "model": name,
            **{str(f["N"]): f["fit_s"] for f in fits if f["model"] == name},
            **next(s for s in speed if s["model"] == name),
        }
        for name in MODEL_NAMES
    ]
    print_table(
        table,
        [
            ("model", "model", "s"),
            *[(str(n), f"N={n}", ".3g") for n in sizes],
            ("slope_all", "log-log slope", ".2f"),
            ("slope_top", "slope (2 largest)", ".2f"),
        ],
    )
    print(f"\nEager predict ({test.x.shape[0]} held-out samples) and step (batch 1)")
    print_table(
        speed,
        [
            ("model", "model", "s"),
            ("predict_samples_per_s", "predict samples/s", ".3g"),
            ("step_median_us", "step median us", ".0f"),
            ("step_p99_us", "step p99 us", ".0f"),
        ],
    )
    load = load_average_since(load_start)
    configs = QUICK_CONFIGS if args.quick else BENCH_CONFIGS
    save_results(
        args,
        "model",
        {
            "sizes": sizes,
            "configs": configs,
            "load_average": load,
            "fit": fits,
            "speed": speed,
        },
    )


if __name__ == "__main__":
    main()
