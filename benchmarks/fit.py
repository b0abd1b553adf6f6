"""GP-IT2PFL fit time against the number of training samples N, by stage, and the GP membership
fit by optimiser.

Sections:

* the whole ``GPIT2PFL(GPIT2PFLConfig()).fit`` on N samples of the synthetic coupled-limb data
  (1000-sample episodes), N = 1e3 .. 1e6 (``--max-n``), split into its stages (derivative
  filter, fuzzy c-means, GP membership, RLS consequents: the model's own methods timed in place)
  with the log-log slope of the total; a log-log plot ``results/fit_time.png``;
* the GP membership hyperparameter fit alone (8 rules, m = 256 observations, the default
  config's), which does not grow with N: GPyTorch's ``ExactMarginalLogLikelihood`` with autograd
  and Adam (the reference the fit used to call), the plain-torch closed-form gradient with the
  same Adam iterations in float64, the same in float32 (``gp_fit_float32``, the default), with a
  quarter, half and twice the steps, and L-BFGS (``optimizer="lbfgs"``), with the marginal
  log-likelihood each reaches (in float64);
* the whole fit again with each of the default's two fast paths off, for N up to 1e5: the GP
  iterations in float64 (``gp_fit_float32=False``) and the RLS recursion sample by sample
  (``rls_least_squares=False``), the computations of ``GPIT2PFLConfig.paper()``.

Runs single-threaded unless ``--threads`` says otherwise.

Run: ``python benchmarks/fit.py [--quick] [--threads N] [--max-n N]``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from pathlib import Path

import gpytorch
import torch
from _common import (
    RESULTS_DIR,
    base_parser,
    load_average_since,
    parse_args,
    print_table,
    save_results,
)
from model import loglog_slope

from torch_it2pf import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.membership import GPMembership
from torch_it2pf.membership._gpytorch_model import MembershipExactGP
from torch_it2pf.synthetic import make_coupled_limb_benchmark

EPISODE = 1000
STAGES = {
    "_kinematics": "filter",
    "_cluster": "fcm",
    "_fit_membership": "gp",
    "_fit_consequents": "rls",
}


def timed_fit(n: int, config: GPIT2PFLConfig) -> dict[str, float]:
    """Seconds of one fit on ``n`` samples, in total and per stage."""
    data = make_coupled_limb_benchmark(
        n_episodes=max(1, math.ceil(n / EPISODE)), samples_per_episode=min(n, EPISODE), seed=0
    )
    x, y, episodes = data.x[:n], data.y[:n], data.episode_index[:n]
    model = GPIT2PFL(config)
    seconds = dict.fromkeys(STAGES.values(), 0.0)
    for method, stage in STAGES.items():
        inner = getattr(model, method)

        @functools.wraps(inner)
        def wrapper(*args, inner=inner, stage=stage, **kwargs):
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[stage] += time.perf_counter() - start

        setattr(model, method, wrapper)
    start = time.perf_counter()
    model.fit(x, y, data.dt, episodes)
    total = time.perf_counter() - start
    return {
        "n": n,
        "total_s": total,
        **{f"{k}_s": v for k, v in seconds.items()},
        "other_s": total - sum(seconds.values()),
    }


def gpytorch_adam(gp: GPMembership, n_iter: int, lr: float = 0.05) -> None:
    """The membership fit as it ran through GPyTorch and autograd (the reference)."""
    l = gp.n_rules
    likelihood = gpytorch.likelihoods.GaussianLikelihood(batch_shape=torch.Size([l]))
    train_x = gp.train_x.unsqueeze(0).expand(l, -1, -1)
    with torch.no_grad():
        train_y = gp.train_y
    model = MembershipExactGP(train_x, train_y, gp.centers, float(gp.chi.detach()), likelihood).to(
        gp.centers.dtype
    )
    with torch.no_grad():
        model.covar_module.outputscale = gp.outputscale.detach().clone()
        model.covar_module.base_kernel.lengthscale = gp.lengthscale.detach().reshape(l, 1, 1)
        likelihood.noise = gp.noise_std.detach().pow(2).reshape(l, 1)
    likelihood.raw_noise.requires_grad_(False)
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    model.train()
    likelihood.train()
    for _ in range(n_iter):
        optimizer.zero_grad()
        (-mll(model(train_x), train_y).sum()).backward()
        optimizer.step()
    with torch.no_grad():
        gp.raw_outputscale.copy_(model.covar_module.raw_outputscale)
        gp.raw_lengthscale.copy_(model.covar_module.base_kernel.raw_lengthscale.reshape(l))


def membership_rows(n_iter: int, m: int) -> list[dict]:
    """The GP membership fit of the default model on 4000 samples, by optimiser."""
    data = make_coupled_limb_benchmark(n_episodes=4, samples_per_episode=EPISODE, seed=0)
    model = GPIT2PFL(GPIT2PFLConfig(gp_observations=m, gp_iterations=0)).fit(
        data.x, data.y, data.dt, data.episode_index
    )
    z_measured = model.input_scaler.transform(data.x)
    z_filtered = model.features(data.x, data.dt, data.episode_index)[0]
    centers, chi = model.membership.centers.clone(), float(model.membership.chi.detach())
    # the default's Adam steps against a quarter, half and twice as many: the likelihood keeps
    # rising with the steps while sigma^2 shrinks, so no stopping rule reaches the default's
    # likelihood sooner (it is not converged; L-BFGS converges to sigma^2 ~ 0)
    runs = [("gpytorch + autograd, adam", "gpytorch", n_iter, False)]
    runs += [("closed-form gradient, adam", "adam", n_iter, False)]
    runs += [("closed-form gradient, adam, float32 iterations", "adam", n_iter, True)]
    runs += [
        (f"closed-form gradient, adam, {k} steps", "adam", k, False)
        for k in sorted({max(1, n_iter // 4), max(1, n_iter // 2), 2 * n_iter})
    ]
    runs += [("closed-form gradient, lbfgs", "lbfgs", n_iter, False)]
    rows = []
    for label, optimizer, steps, float32 in runs:
        gp = GPMembership(centers, chi)
        gp.fit(z_filtered, z_measured, n_observations=m, learn_hyperparameters=False)
        start = time.perf_counter()
        if optimizer == "gpytorch":
            gpytorch_adam(gp, steps)
        else:
            gp.fit(
                z_filtered,
                z_measured,
                n_observations=m,
                n_iter=steps,
                optimizer=optimizer,
                fit_float32=float32,
            )
        seconds = time.perf_counter() - start
        mll = gp.marginal_log_likelihood()
        with torch.no_grad():
            rows.append(
                {
                    "fit": label,
                    "seconds": seconds,
                    "mll_per_obs_mean": float(mll.mean()),
                    "outputscale_mean": float(gp.outputscale.mean()),
                    "lengthscale_mean": float(gp.lengthscale.mean()),
                }
            )
    return rows


def plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6))
    sizes = [r["n"] for r in rows]
    for key, label in (("total_s", "total"), *((f"{s}_s", s) for s in STAGES.values())):
        ax.loglog(sizes, [max(r[key], 1e-4) for r in rows], marker="o", label=label)
    ax.set_xlabel("training samples N")
    ax.set_ylabel("fit time (s), one thread")
    ax.set_title("GP-IT2PFL fit (default config)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = base_parser(__doc__.splitlines()[0])
    parser.add_argument(
        "--max-n", type=int, default=1_000_000, help="largest N of the fit-time table (default 1e6)"
    )
    args = parse_args(parser, default_threads=1)
    load_start = os.getloadavg()[0]
    if args.quick:
        sizes, n_iter, m = [300, 1000], 5, 32
        config = GPIT2PFLConfig(gp_observations=m, gp_iterations=n_iter)
    else:
        sizes = [n for n in (1000, 4000, 10_000, 100_000, 1_000_000) if n <= args.max_n]
        n_iter, m, config = 100, 256, GPIT2PFLConfig()
    timed_fit(sizes[0], config)  # warm-up: lazy imports and first-call initialisation
    fits = [timed_fit(n, config) for n in sizes]
    slope = loglog_slope(sizes, [r["total_s"] for r in fits])
    print(
        f"\nGP-IT2PFL fit time against N (s), {torch.get_num_threads()} thread(s); "
        f"log-log slope of the total {slope:.2f}"
    )
    columns = [
        ("n", "N", "d"),
        ("total_s", "total", ".2f"),
        ("filter_s", "filter", ".2f"),
        ("fcm_s", "FCM", ".2f"),
        ("gp_s", "GP membership", ".2f"),
        ("rls_s", "RLS", ".2f"),
        ("other_s", "other", ".2f"),
    ]
    print_table(fits, columns)
    variants = {}
    for key, label, change in (
        ("gp_float64", "gp_fit_float32=False (the GP iterations in float64)", "gp_fit_float32"),
        ("rls_recursion", "rls_least_squares=False (RLS sample by sample)", "rls_least_squares"),
    ):
        variant = dataclasses.replace(config, **{change: False})
        variants[key] = [timed_fit(n, variant) for n in sizes if n <= 100_000]
        print(f"\nThe same with {label}")
        print_table(variants[key], columns)
    membership = membership_rows(n_iter, m)
    print(f"\nGP membership hyperparameter fit ({n_iter} iterations at most, m = {m})")
    print_table(
        membership,
        [
            ("fit", "fit", "s"),
            ("seconds", "s", ".2f"),
            ("mll_per_obs_mean", "MLL / obs (mean over rules)", ".5f"),
            ("outputscale_mean", "sigma^2", ".3g"),
            ("lengthscale_mean", "eta", ".3g"),
        ],
    )
    load = load_average_since(load_start)
    save_results(
        args,
        "fit",
        {
            "fit_time": fits,
            "fit_time_gp_float64": variants["gp_float64"],
            "fit_time_rls_recursion": variants["rls_recursion"],
            "loglog_slope": slope,
            "membership_fit": membership,
            "load_average": load,
        },
    )
    if not args.quick:  # the plot goes next to the JSON, so --output leaves the committed one
        figure = (Path(args.output).parent if args.output else RESULTS_DIR) / "fit_time.png"
        plot(fits, figure)
        print(f"wrote {figure}")


if __name__ == "__main__":
    main()
