"""How fast a TorchScript GP-IT2PFL step can be on this machine: the interpreter's cost per
operation and a hand-cut chain of the default step's operations.

The exported step (``benchmarks/streaming.py``) runs about 85 small tensor operations at batch 1.
This script measures, in one process with one thread under ``torch.inference_mode()``:

* the cost of one scripted call that does nothing (``step(x, state) -> (x, state)``);
* the cost of one small elementwise operation inside a scripted function (the slope between
  chains of 10 and 50 additions on a ``(1, 3)`` tensor);
* a lower bound for a TorchScript step of the default model's sizes (n = p = 3 inputs and
  outputs, l = 8 rules, m = 256 GP observations, a rank-47 variance projection, 256
  type-reduction vertices): the derivative filter (the model's own module), input saturation,
  regressor, FCM grade, GP band, vertex type reduction and output saturation written as one
  function with fewer operations than the exported step (the z-score folded into one
  ``addcmul``, the FCM distances and the GP kernel exponent from one product, no input or state
  checks, no stream-start branch), on random buffers of those shapes; and the same chain with
  the kernel evaluated at 100 or 48 inducing points per rule instead of the 256 observations
  (what an inducing-point membership could save).

The chain is not a model (its buffers are random; it checks nothing): it is what the interpreter
charges for the computation, so a TorchScript export cannot be much faster than it here.

Run: ``python benchmarks/torchscript_floor.py [--quick]``.
"""

from typing import Final

import torch
from _common import base_parser, parse_args, print_table, save_results, time_call
from torch import Tensor, nn

from torch_it2pf.filtering import DerivativeFilter

F64 = torch.float64
N_IN, N_OUT, RULES, RANK = 3, 3, 8, 47


class EmptyStep(nn.Module):
    """A scripted ``step`` that returns its arguments."""

    @torch.jit.export
    def step(
        self, x: Tensor, state: tuple[Tensor, Tensor, Tensor]
    ) -> tuple[Tensor, tuple[Tensor, Tensor, Tensor]]:
        return x, state


def additions(count: int):
    """A TorchScript function adding 1 to a tensor ``count`` times, written out (no loop)."""
    body = "\n".join(["    x = x + 1.0"] * count)
    source = f"def chain(x: Tensor) -> Tensor:\n{body}\n    return x\n"
    return torch.jit.CompilationUnit(source).chain


class MinimalStep(nn.Module):
    """The default step's computation in few operations, on random buffers of its shapes.

    Args:
        kernel_points: kernel evaluations per rule (256: the GP observations).
    """

    # constants of the scripted module
    points: Final[int]
    n_in: Final[int]
    n_out: Final[int]
    rules: Final[int]
    rank: Final[int]

    def __init__(self, kernel_points: int) -> None:
        super().__init__()
        generator = torch.Generator().manual_seed(0)

        def rand(*shape: int) -> Tensor:
            return torch.rand(*shape, generator=generator, dtype=F64)

        buffers = {
            "shift": rand(N_IN),
            "inv_std": rand(N_IN) + 1,
            "ones": torch.ones(1, 1, dtype=F64),
            "kin_lower": -rand(N_IN, 3) - 1,
            "kin_upper": rand(N_IN, 3) + 1,
            "kin_margin": rand(N_IN, 3) + 0.1,
            "rule_weight": rand(N_OUT * RULES, 3 * N_IN),
            "rule_bias": rand(N_OUT * RULES),
            "feature_map": 0.1 * rand(2 * N_IN + 1, RULES + RULES * kernel_points),
            "kernel_bias": -rand(RULES, 1, kernel_points),
            "kernel_scale": rand(RULES, 1, 1),
            "fcm_exponent": torch.tensor(-2.0, dtype=F64),
            "projection": 0.01 * rand(RULES, kernel_points, 1 + RANK),
            "outputscale": rand(RULES) + 1,
            "band": torch.tensor([-1.0, 1.0], dtype=F64).reshape(2, 1, 1),
            "vertices": rand(2 * RULES, 2**RULES),
            "out_lower": -rand(N_OUT) - 1,
            "out_upper": rand(N_OUT) + 1,
            "out_margin": rand(N_OUT) + 0.1,
            "out_shift": rand(N_OUT),
            "out_half_scale": rand(N_OUT),
        }
        for name, value in buffers.items():
            self.register_buffer(name, value)
        self.points = kernel_points
        self.derivative_filter = DerivativeFilter(0.01, gate=100.0)  # the model's own filter
        self.n_in, self.n_out, self.rules, self.rank = N_IN, N_OUT, RULES, RANK

    @torch.jit.export
    def step(
        self, x: Tensor, state: tuple[Tensor, Tensor, Tensor]
    ) -> tuple[Tensor, tuple[Tensor, Tensor, Tensor]]:
        mean, cov, started = state
        z = torch.addcmul(self.shift, x, self.inv_std)
        mean, cov = self.derivative_filter.advance(z, mean, cov)[3:]
        inside = torch.clamp(mean, self.kin_lower, self.kin_upper)
        kin = torch.addcmul(inside, self.kin_margin, torch.tanh((mean - inside) / self.kin_margin))
        rules = nn.functional.linear(kin.reshape(1, -1), self.rule_weight, self.rule_bias)
        rules = rules.reshape(1, self.n_out, self.rules)
        pos = mean[..., 0]
        features = torch.cat([pos, pos * pos, self.ones], -1).mm(self.feature_map)
        distances = features.narrow(-1, 0, self.rules).clamp_min(2.2250738585072014e-308)
        prior = torch.softmax(torch.xlogy(self.fcm_exponent, distances), -1)
        offset = features.narrow(-1, self.rules, self.rules * self.points).view(
            1, self.rules, self.points
        )
        kernel = torch.addcmul(self.kernel_bias, self.kernel_scale, offset.transpose(0, 1)).exp()
        projected = torch.bmm(kernel, self.projection).transpose(0, 1)
        gp_mean = prior + projected.select(-1, 0)
        variance = self.outputscale - projected.narrow(-1, 1, self.rank).square().sum(-1)
        std = variance.clamp_min(1e-300).sqrt()
        bounds = torch.addcmul(gp_mean, std, self.band).clamp(0.0, 1.0)
        weights = bounds.transpose(0, 1).reshape(1, 1, 2 * self.rules).clamp_min(2.0**-1000)
        numerator = (torch.cat([rules, rules], -1) * weights) @ self.vertices
        average = numerator / (weights @ self.vertices)
        interval = torch.stack([average.amin(-1), average.amax(-1)], 1)
        inside = torch.clamp(interval, self.out_lower, self.out_upper)
        interval = torch.addcmul(
            inside, self.out_margin, torch.tanh((interval - inside) / self.out_margin)
        )
        y = torch.addcmul(self.out_shift, interval.sum(1), self.out_half_scale)
        return y, (mean, cov, started)


def step_call(module, x: Tensor, state):
    return lambda: module.step(x, state)


def main() -> None:
    args = parse_args(base_parser(__doc__.splitlines()[0]), default_threads=1)
    repeats, warmup = (200, 20) if args.quick else (5000, 500)
    x = torch.rand(1, N_IN, dtype=F64)
    state = (
        torch.zeros(1, N_IN, 3, dtype=F64),
        torch.eye(3, dtype=F64).expand(1, N_IN, 3, 3).contiguous(),
        torch.ones(1, dtype=torch.bool),
    )
    small = torch.rand(1, 3, dtype=F64)
    chains = {count: additions(count) for count in (10, 50)}
    calls = {
        "scripted call that does nothing": step_call(torch.jit.script(EmptyStep()), x, state),
        "10 additions": lambda: chains[10](small),
        "50 additions": lambda: chains[50](small),
    }
    for points in (256, 100, 48):
        label = f"hand-cut step, kernel at {points} points per rule"
        calls[label] = step_call(torch.jit.script(MinimalStep(points)), x, state)
    rows = []
    with torch.inference_mode():
        for label, call in calls.items():
            timing = time_call(call, repeats=repeats, warmup=warmup)
            rows.append({"part": label, "median_us": 1e6 * timing["median_s"], **timing})
    per_op = (rows[2]["median_us"] - rows[1]["median_us"]) / 40
    rows.append({"part": "one small elementwise operation (slope)", "median_us": per_op})
    print(f"\nTorchScript cost at batch 1, {torch.get_num_threads()} thread(s) (median us)")
    print_table(rows, [("part", "part", "s"), ("median_us", "median us", ".1f")])
    save_results(args, "torchscript_floor", {"rows": rows})


if __name__ == "__main__":
    main()
