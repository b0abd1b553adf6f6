"""GP-IT2PFL evaluation against peer libraries: PyIT2FLS (IT2 TSK) and GPyTorch (exact GP).

A GP-IT2PFL model (registry defaults: l = 8 rules, m = 256 GP observations, eq 11 regressor of
D = 28 columns) is fitted on 4 episodes of the synthetic coupled-limb data and evaluated on a
held-out episode, on the same inputs by every contender; each comparison checks that both sides
compute the same numbers while it times them.

* **IT2 TSK evaluation.** PyIT2FLS's ``IT2TSK`` gets the same rule structure: l rules over the 3
  z-scored inputs (product t-norm), each with a Gaussian IT2 set of uncertain width per input
  (``IT2FS_Gaussian_UncertStd``, centred on the rule's FCM centre; the two widths fitted by least
  squares to our LMF and UMF at the evaluation points: PyIT2FLS has no GP membership) and
  consequents ``y^j = H^j Z_i`` (the D regressor columns are passed as further input variables
  with our coefficients; PyIT2FLS's consequents are linear in its inputs), type-reduced by its
  EIASC. Timed per sample (a Python loop) against the same Gaussian system evaluated in torch
  (our exact type reducer), which must give PyIT2FLS's outputs, and against our exported
  GP-IT2PFL (GP membership, derivative filter, the same rule count, inputs and outputs):
  ``forward`` on the whole episode and ``step`` at batch 1.
* **Type reduction.** On the model's own firing intervals and rule outputs: PyIT2FLS EIASC, KM
  and EKM per sample against :func:`~torch_it2pf.type_reduction.karnik_mendel` on the batch.
* **GP posterior.** GPyTorch's exact GP (``MembershipExactGP``, ``eval()``, posterior mean and
  variance, the prediction cache warm) with our fitted hyperparameters on the same m training
  points, against :meth:`~torch_it2pf.membership.GPMembership.posterior` (eager, cached
  Cholesky) and the exported module's scripted membership (cached factors), at 1 and at 1000
  queries.

Run: ``python benchmarks/peers.py [--quick] [--threads 1]`` (the results file was measured with
``--threads 1``: on a shared 2-core machine a second torch thread waits for preempted workers).
"""

from __future__ import annotations

import os

import gpytorch
import numpy as np
import torch
from _common import (
    base_parser,
    load_average_since,
    parse_args,
    print_table,
    save_results,
    time_call,
)
from model import benchmark_data
from pyit2fls.pyit2fls import (
    IT2TSK,
    EIASC_algorithm,
    EKM_algorithm,
    IT2FS_Gaussian_UncertStd,
    KM_algorithm,
    max_s_norm,
    product_t_norm,
)

from torch_it2pf.export import build_predictor
from torch_it2pf.membership._gpytorch_model import MembershipExactGP
from torch_it2pf.membership.cached_posterior import CachedGPPosterior
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.type_reduction import karnik_mendel


def fit_width(sq_dist: np.ndarray, grade: np.ndarray) -> float:
    """Width s minimising sum (exp(-d^2 / (2 s^2)) - grade)^2, by a log-spaced grid search."""
    widths = np.geomspace(0.02, 20.0, 600)
    fits = np.exp(-sq_dist[:, None] / (2.0 * widths[None, :] ** 2))
    return float(widths[np.argmin(((fits - grade[:, None]) ** 2).sum(0))])


def gaussian_system(model: GPIT2PFL, z: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor):
    """Centres ``(l, n)`` and widths ``(l, 2)`` of Gaussian IT2 sets fitted to our FOU."""
    centers = model.membership.centers.numpy()
    sq = ((z.numpy()[:, None, :] - centers[None]) ** 2).sum(-1)  # (N, l)
    widths = np.array(
        [
            [fit_width(sq[:, j], lower[:, j].numpy()), fit_width(sq[:, j], upper[:, j].numpy())]
            for j in range(len(centers))
        ]
    )
    return centers, np.sort(widths, axis=1)  # LMF width <= UMF width


def pyit2fls_system(model: GPIT2PFL, centers: np.ndarray, widths: np.ndarray) -> IT2TSK:
    """The IT2 TSK system of :func:`gaussian_system` with our consequents, in PyIT2FLS."""
    h = model.consequents().detach().numpy()  # (l, p, D), normalised outputs
    mean, std = model.output_mean.numpy(), model.output_std.numpy()
    n, (n_rules, p, width) = centers.shape[1], h.shape
    system = IT2TSK(product_t_norm, max_s_norm)
    names = [f"z{i}" for i in range(n)] + [f"r{d}" for d in range(width)]
    for name in names:
        system.add_input_variable(name)
    for k in range(p):
        system.add_output_variable(f"y{k}")
    domain = np.linspace(-5.0, 5.0, 11)  # only used by PyIT2FLS's plotting
    for j in range(n_rules):
        centre, spread = widths[j].mean(), widths[j, 1] - widths[j, 0]
        antecedent = [
            (f"z{i}", IT2FS_Gaussian_UncertStd(domain, [centers[j, i], centre, spread, 1.0]))
            for i in range(n)
        ]
        consequent = [
            (
                f"y{k}",
                {
                    "const": float(mean[k]),
                    **{f"z{i}": 0.0 for i in range(n)},
                    **{f"r{d}": float(std[k] * h[j, k, d]) for d in range(width)},
                },
            )
            for k in range(p)
        ]
        system.add_rule(antecedent, consequent)
    return system


def torch_gaussian_system(model, centers, widths, z, regressors):
    """The same Gaussian IT2 TSK system in torch: crisp outputs ``(N, p)``."""
    sq = (z.unsqueeze(-2) - torch.as_tensor(centers)).square().sum(-1)
    w = torch.as_tensor(widths)
    lower, upper = (torch.exp(-sq / (2.0 * w[:, k] ** 2)) for k in (0, 1))
    rules = torch.einsum("nd,lpd->npl", regressors, model.consequents())
    rules = rules * model.output_std.unsqueeze(-1) + model.output_mean.unsqueeze(-1)
    y_l, y_r = karnik_mendel(rules, lower.unsqueeze(-2), upper.unsqueeze(-2))
    return 0.5 * (y_l + y_r)


@torch.no_grad()
def tsk_rows(model, x, dt, subset, repeats):
    kin = model.features(x, dt, causal=True)
    z, regressors = kin.position, model.regressor(kin)
    with torch.no_grad():
        lower, upper = model.firing_interval(z)
    centers, widths = gaussian_system(model, z, lower, upper)
    system = pyit2fls_system(model, centers, widths)
    inputs = [
        {
            **{f"z{i}": float(v) for i, v in enumerate(z[t])},
            **{f"r{d}": float(v) for d, v in enumerate(regressors[t])},
        }
        for t in range(subset)
    ]
    outputs = np.zeros((subset, model.n_outputs))

    def run_pyit2fls():
        for t, sample in enumerate(inputs):
            out = system.evaluate(sample)
            outputs[t] = [out[f"y{k}"] for k in range(model.n_outputs)]

    py = time_call(run_pyit2fls, repeats=repeats, warmup=0)
    with torch.no_grad():
        same = time_call(
            lambda: torch_gaussian_system(model, centers, widths, z, regressors), repeats=repeats
        )
        ours_same = torch_gaussian_system(model, centers, widths, z, regressors)
    exported = torch.jit.script(build_predictor(model))
    seq = x.unsqueeze(0)
    with torch.inference_mode():
        forward = time_call(lambda: exported.forward_details(seq), repeats=repeats)
        state, index = exported.init_state(1), 0

        def one_step():
            nonlocal state, index
            *_, state = exported.step_details(x[index % x.shape[0]].unsqueeze(0), state)
            index += 1

        step = time_call(one_step, repeats=50 * repeats, warmup=5 * repeats)
    sq = (z.unsqueeze(-2) - torch.as_tensor(centers)).square().sum(-1)
    fitted = {
        k: torch.exp(-sq / (2.0 * torch.as_tensor(widths)[:, i] ** 2))
        for i, k in enumerate(("lower", "upper"))
    }
    agreement = {
        "max_abs_pyit2fls_vs_torch_same_system": float(
            np.abs(outputs - ours_same[:subset].numpy()).max()
        ),
        "gaussian_fit_mean_abs_lmf": float((fitted["lower"] - lower).abs().mean()),
        "gaussian_fit_mean_abs_umf": float((fitted["upper"] - upper).abs().mean()),
        "gp_fou_mean_width": float((upper - lower).mean()),
    }
    n_samples = x.shape[0]
    rows = [
        {
            "engine": "PyIT2FLS IT2TSK.evaluate (Gaussian IT2 sets, EIASC)",
            "samples": subset,
            "samples_per_s": subset / py["median_s"],
            "timing": py,
        },
        {
            "engine": "torch, the same Gaussian system (exact KM), batch",
            "samples": n_samples,
            "samples_per_s": n_samples / same["median_s"],
            "timing": same,
        },
        {
            "engine": "exported GP-IT2PFL forward_details, batch (GP, filter)",
            "samples": n_samples,
            "samples_per_s": n_samples / forward["median_s"],
            "timing": forward,
        },
        {
            "engine": "exported GP-IT2PFL step_details, batch 1",
            "samples": 1,
            "samples_per_s": 1.0 / step["median_s"],
            "timing": step,
        },
    ]
    for row in rows:
        row["ratio_vs_pyit2fls"] = row["samples_per_s"] / rows[0]["samples_per_s"]
    return rows, agreement, (lower, upper, regressors)


@torch.no_grad()
def type_reduction_rows(model, lower, upper, regressors, subset, repeats):
    rules = torch.einsum("nd,lpd->npl", regressors, model.consequents())  # (N, p, l)
    y_l, y_r = karnik_mendel(rules, lower.unsqueeze(-2), upper.unsqueeze(-2))
    ours = time_call(
        lambda: karnik_mendel(rules, lower.unsqueeze(-2), upper.unsqueeze(-2)), repeats=repeats
    )
    n_samples = rules.shape[0] * rules.shape[1]
    rows = [
        {
            "method": "ours, karnik_mendel exact (batch)",
            "intervals": n_samples,
            "intervals_per_s": n_samples / ours["median_s"],
            "max_abs_diff": 0.0,
            "timing": ours,
        }
    ]
    samples = [
        (
            np.stack(
                [rules[t, k].numpy(), rules[t, k].numpy(), lower[t].numpy(), upper[t].numpy()],
                axis=-1,
            ),
            float(y_l[t, k]),
            float(y_r[t, k]),
        )
        for t in range(subset)
        for k in range(rules.shape[1])
    ]
    for name, algorithm in (
        ("EIASC", EIASC_algorithm),
        ("KM", KM_algorithm),
        ("EKM", EKM_algorithm),
    ):
        out = np.zeros((len(samples), 2))

        def run(algorithm=algorithm, out=out):
            for i, (intervals, _, _) in enumerate(samples):
                out[i] = algorithm(intervals)

        timing = time_call(run, repeats=repeats, warmup=0)
        reference = np.array([[left, right] for _, left, right in samples])
        rows.append(
            {
                "method": f"PyIT2FLS {name} (per interval)",
                "intervals": len(samples),
                "intervals_per_s": len(samples) / timing["median_s"],
                "max_abs_diff": float(np.abs(out - reference).max()),
                "timing": timing,
            }
        )
    for row in rows:
        row["ours_over_this"] = rows[0]["intervals_per_s"] / row["intervals_per_s"]
    return rows


def gpytorch_model(gp):
    l = gp.n_rules
    likelihood = gpytorch.likelihoods.GaussianLikelihood(batch_shape=torch.Size([l]))
    with torch.no_grad():
        train_y = gp.train_y
    model = MembershipExactGP(
        gp.train_x.unsqueeze(0).expand(l, -1, -1),
        train_y,
        gp.centers,
        float(gp.chi.detach()),
        likelihood,
    ).double()
    model.covar_module.outputscale = gp.outputscale.detach()
    model.covar_module.base_kernel.lengthscale = gp.lengthscale.detach().reshape(l, 1, 1)
    likelihood.noise = gp.noise_std.detach().pow(2).reshape(l, 1)
    return model.eval()


def gp_rows(gp, z, query_counts, repeats):
    reference = gpytorch_model(gp)
    cached = torch.jit.script(CachedGPPosterior(gp))
    alpha, l = float(gp.alpha.detach()), gp.n_rules
    rows = []
    for count in query_counts:
        q = z[:count]

        def gpytorch_call(q=q):
            with torch.no_grad(), gpytorch.settings.fast_computations(False, False, False):
                out = reference(q.unsqueeze(0).expand(l, -1, -1))
                return out.mean, out.variance

        first = time_call(gpytorch_call, repeats=1, warmup=0)  # builds the prediction cache
        ref_mean, ref_var = gpytorch_call()
        ref_std = ref_var.clamp_min(0).sqrt().T
        with torch.no_grad():
            prior = gp.prior(q)
            mean, std = gp.posterior(q)
            lower, upper = cached(q, prior)
            calls = {
                "GPyTorch exact GP, eval(), warm cache": gpytorch_call,
                "ours GPMembership.posterior, eager": lambda q=q: gp.posterior(q),
                "ours exported membership, scripted": lambda q=q, p=prior: cached(q, p),
            }
            ref_lower = (ref_mean.T - alpha * ref_std).clamp(0, 1)
            diffs = {
                "mean": float((mean - ref_mean.T).abs().max()),
                "std": float((std - ref_std).abs().max()),
                "bounds": float(
                    torch.maximum(
                        (lower - ref_lower).abs(),
                        (upper - (ref_mean.T + alpha * ref_std).clamp(0, 1)).abs(),
                    ).max()
                ),
            }
            errors = {
                "GPyTorch exact GP, eval(), warm cache": {},
                "ours GPMembership.posterior, eager": {
                    "max_abs_mean_diff": diffs["mean"],
                    "max_abs_std_diff": diffs["std"],
                },
                "ours exported membership, scripted": {"max_abs_bound_diff": diffs["bounds"]},
            }
            timings = {
                engine: time_call(call, repeats=repeats, warmup=3) for engine, call in calls.items()
            }
        base = timings["GPyTorch exact GP, eval(), warm cache"]["median_s"]
        for engine, timing in timings.items():
            rows.append(
                {
                    "queries": count,
                    "engine": engine,
                    "median_us": 1e6 * timing["median_s"],
                    "gpytorch_over_this": base / timing["median_s"],
                    "max_abs_diff": max(errors[engine].values(), default=None),
                    **errors[engine],
                    "timing": timing,
                }
            )
        rows[-3]["first_call_us"] = 1e6 * first["median_s"]
    return rows


def main() -> None:
    args = parse_args(base_parser(__doc__.splitlines()[0]))
    if args.quick:
        n_train, config, subset, repeats, queries = (
            1000,
            {"gp_observations": 64, "gp_iterations": 5},
            20,
            2,
            (1, 50),
        )
    else:
        n_train, config, subset, repeats, queries = 4000, {}, 200, 5, (1, 1000)
    load_start = os.getloadavg()[0]
    train, test = benchmark_data(n_train, 1)
    model = GPIT2PFL(GPIT2PFLConfig(**config)).fit(train.x, train.y, train.dt, train.episode_index)
    tsk, agreement, (lower, upper, regressors) = tsk_rows(model, test.x, test.dt, subset, repeats)
    print(
        f"\nIT2 TSK evaluation, l = {model.n_rules} rules, n = 3 inputs, p = 3 outputs, "
        f"D = {regressors.shape[1]} regressors, float64"
    )
    print_table(
        tsk,
        [
            ("engine", "engine", "s"),
            ("samples", "samples", "d"),
            ("samples_per_s", "samples/s", ".3g"),
            ("ratio_vs_pyit2fls", "vs PyIT2FLS", ".3g"),
        ],
    )
    print("agreement: " + ", ".join(f"{k} {v:.2e}" for k, v in agreement.items()))
    reduction = type_reduction_rows(model, lower, upper, regressors, subset, repeats)
    print(f"\nType reduction of the model's own intervals (R = {model.n_rules}), float64")
    print_table(
        reduction,
        [
            ("method", "method", "s"),
            ("intervals", "intervals", "d"),
            ("intervals_per_s", "intervals/s", ".3g"),
            ("ours_over_this", "ours faster by", ".3g"),
            ("max_abs_diff", "max |diff| vs ours", ".2e"),
        ],
    )
    with torch.no_grad():
        z = model.features(test.x, test.dt, causal=True).position
    gp = gp_rows(model.membership, z, queries, repeats)
    print(
        f"\nGP membership posterior, l = {model.n_rules} GPs, "
        f"m = {model.membership.train_x.shape[0]} observations"
    )
    print_table(
        gp,
        [
            ("queries", "queries", "d"),
            ("engine", "engine", "s"),
            ("median_us", "median us", ".4g"),
            ("gpytorch_over_this", "GPyTorch time / this", ".3g"),
            ("max_abs_diff", "max |diff| vs GPyTorch", ".2e"),
        ],
    )
    load = load_average_since(load_start)
    save_results(
        args,
        "peers",
        {
            "n_train": n_train,
            "config": config,
            "pyit2fls_subset": subset,
            "load_average": load,
            "it2_tsk": tsk,
            "agreement": agreement,
            "type_reduction": reduction,
            "gp_posterior": gp,
        },
    )


if __name__ == "__main__":
    main()
