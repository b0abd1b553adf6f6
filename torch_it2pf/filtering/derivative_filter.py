"""Streaming, TorchScript-compatible form of the causal derivative estimator (paper eq 7).

The constant-acceleration model is linear, so the UKF of
:func:`~torch_it2pf.filtering.estimate_derivatives` equals the Kalman filter; this module runs
that Kalman filter in closed form, one sample per :meth:`DerivativeFilter.step`, with the state
``(mean (*batch, n, 3), cov (*batch, n, 3, 3))`` passed in and out explicitly. Each dimension's
measurement is scalar, so the update needs no matrix inverse.
"""

from collections.abc import Sequence
from typing import Final

import torch
from torch import Tensor, nn

from ._checks import check_trailing
from .constant_acceleration import ca_block
from .derivatives import (
    DEFAULT_INITIAL_STD,
    DEFAULT_MEASUREMENT_NOISE,
    DEFAULT_PROCESS_NOISE,
    initial_covariance,
)

__all__ = ["DerivativeFilter"]

_PREDICTED = 11  # columns of the predicted rows (DerivativeFilter._update)


class DerivativeFilter(nn.Module):
    """Causal position/velocity/acceleration estimator for a streaming control loop.

    ``init_state(x_0)`` then ``step(x_t, mean, cov)`` for t = 1, 2, ... reproduces
    ``estimate_derivatives(x, dt, causal=True)`` sample by sample (same defaults, same
    initialisation); call ``init_state`` again at an episode boundary.

    Args:
        dt: sample time in seconds, ``> 0``.
        process_noise: white-jerk standard deviation ``sigma_j`` (z units / s^3).
        measurement_noise: measurement noise standard deviation ``sigma_r`` (z units), ``> 0``.
        initial_std: prior standard deviation of velocity and acceleration at an episode start.
        gate: a sample whose innovation exceeds ``gate`` standard deviations of its predicted
            distribution, ``|x - x_pred| > gate sqrt(P_pp + sigma_r^2)``, is rejected for that
            dimension (the prediction stands), so one glitch (a 1000 m spike) cannot poison
            seconds of estimates; in the first episode of every shipped dataset and synthetic
            operator profile the largest innovation is under 6 standard deviations. A
            persistent jump is taken once the predicted variance has grown past it (a few
            tenths of a second). ``inf`` disables the gate.
        dtype: dtype of the model buffers (inputs must match it).
    """

    gate: Final[float]  # constants of the scripted module
    gate_squared: Final[float]

    transition: Tensor
    process_noise: Tensor
    initial_cov: Tensor
    measurement_var: Tensor
    step_weight: Tensor
    start_weight: Tensor
    cov_index: Tensor
    gate_bound: Tensor
    zero: Tensor
    one: Tensor

    def __init__(
        self,
        dt: float,
        *,
        process_noise: float = DEFAULT_PROCESS_NOISE,
        measurement_noise: float = DEFAULT_MEASUREMENT_NOISE,
        initial_std: Sequence[float] = DEFAULT_INITIAL_STD,
        gate: float = float("inf"),
        dtype: torch.dtype = torch.float64,
    ):
        super().__init__()
        if not measurement_noise > 0:
            raise ValueError(f"measurement_noise must be > 0, got {measurement_noise}")
        if not gate > 0:
            raise ValueError(f"gate must be > 0 (inf: no gate), got {gate}")
        self.gate = float(gate)
        self.gate_squared = self.gate * self.gate
        transition, noise = ca_block(dt, process_noise, dtype)
        self.register_buffer("transition", transition)
        self.register_buffer("process_noise", noise)
        self.register_buffer(
            "initial_cov", initial_covariance(measurement_noise, initial_std, dtype)
        )
        self.register_buffer("measurement_var", torch.tensor(measurement_noise**2, dtype=dtype))
        # one row per dimension: [m (3), vec P (9), x, 1] -> the 11 predicted columns
        # [F m (3), s, nu, the six entries i <= j of F P F^T + Q (row 0 first)], where
        # s = P_00 + sigma_r^2 and nu = x - (F m)_0 (the last input row is the bias)
        upper = [(i, j) for i in range(3) for j in range(i, 3)]
        first, second = [i for i, _ in upper], [j for _, j in upper]
        cov_map = torch.kron(transition, transition)[[3 * i + j for i, j in upper]]  # (6, 9)
        weight = torch.zeros(14, _PREDICTED, dtype=dtype)
        weight[:3, :3] = transition.transpose(0, 1)
        weight[3:12, 3] = cov_map[0]
        weight[:3, 4], weight[12, 4] = -transition[0], 1.0
        weight[3:12, 5:] = cov_map.transpose(0, 1)
        weight[13, 3] = noise[0, 0] + self.measurement_var
        weight[13, 5:] = noise[first, second]
        self.register_buffer("step_weight", weight)
        # the first sample: the prior [x0, 0, 0] with initial_cov, no prediction (nu = 0)
        initial = self.initial_cov[first, second]
        start = torch.zeros(2, _PREDICTED, dtype=dtype)
        start[0, 0], start[1, 3], start[1, 5:] = 1.0, initial[0] + self.measurement_var, initial
        self.register_buffer("start_weight", start)
        position = {pair: 5 + k for k, pair in enumerate(upper)}
        self.register_buffer(
            "cov_index",
            torch.tensor([position[(min(i, j), max(i, j))] for i in range(3) for j in range(3)]),
        )
        # the gate as 0-d tensors (comparing with a tensor is cheaper than with a float)
        self.register_buffer("gate_bound", torch.tensor(self.gate_squared, dtype=dtype))
        self.register_buffer("zero", torch.zeros((), dtype=dtype))
        self.register_buffer("one", torch.ones(1, 1, dtype=dtype))

    def _update(self, predicted: Tensor, shape: list[int]) -> tuple[Tensor, Tensor]:
        """Kalman update with each dimension's scalar measurement, gated (class docstring).

        Args:
            predicted: ``(*batch n, 11)``, per dimension ``[F m (3), s, nu, entries (6)]``:
                the predicted mean, the innovation variance ``s``, the innovation ``nu`` and
                the predicted covariance entries ``i <= j`` (row 0 first); rows of 2-D
                products are the cheapest.
            shape: ``(*batch, n)``.

        Returns:
            ``mean (*batch, n, 3)``: ``F m + P[0] nu / s``, and ``cov (*batch, n, 3, 3)``:
            ``P - g g^T s`` with gain ``g = P[0] / s``, ``P`` gathered from its six entries and
            ``g_i g_j`` a product of two numbers, so exactly symmetric.
        """
        s = predicted.narrow(-1, 3, 1)
        block = predicted.narrow(-1, 4, 4)  # [nu, P[0]]
        ratios = block / s  # [nu / s, g]
        # nu^2 / s <= gate^2, i.e. |nu| <= gate sqrt(s): False for NaN too
        accept = (ratios * block).narrow(-1, 0, 1) <= self.gate_bound
        ratios = torch.where(accept, ratios, self.zero)
        mean = torch.addcmul(
            predicted.narrow(-1, 0, 3), block.narrow(-1, 1, 3), ratios.narrow(-1, 0, 1)
        )
        gain = ratios.narrow(-1, 1, 3)
        outer = (gain.unsqueeze(-1) * gain.unsqueeze(-2)).view(-1, 9)
        cov = torch.addcmul(predicted.index_select(-1, self.cov_index), outer, s, value=-1.0)
        return mean.view(shape + [3]), cov.view(shape + [3, 3])

    @torch.jit.export
    def init_state(self, x0: Tensor) -> tuple[Tensor, Tensor]:
        """State after the first sample of an episode.

        Prior: position ``x0``, zero velocity and acceleration, covariance
        ``diag(sigma_r^2, sigma_v0^2, sigma_a0^2)``; then updated with ``x0``.

        Args:
            x0: first sample, shape ``(*batch, n)``.

        Returns:
            ``(mean (*batch, n, 3), cov (*batch, n, 3, 3))``; ``mean[..., k]`` is position,
            velocity, acceleration for k = 0, 1, 2.
        """
        if not torch.jit.is_scripting():
            check_trailing("x0", x0, tuple(x0.shape[-1:]), "(*batch, n)")
        return self.start(x0)

    def start(self, x0: Tensor) -> tuple[Tensor, Tensor]:
        """:meth:`init_state` without the input checks (for ``torch.export``)."""
        column = x0.reshape(-1, 1)
        rows = torch.cat([column, self.one.expand_as(column)], -1)
        return self._update(rows.mm(self.start_weight), list(x0.shape))

    @torch.jit.export
    def step(
        self, x: Tensor, mean: Tensor, cov: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Predict one sample ahead and update with the new sample.

        Args:
            x: new sample, shape ``(*batch, n)``.
            mean: previous state mean, shape ``(*batch, n, 3)``.
            cov: previous state covariance, shape ``(*batch, n, 3, 3)``.

        Returns:
            ``(position, velocity, acceleration)``, each ``(*batch, n)``, then the new
            ``mean (*batch, n, 3)`` and ``cov (*batch, n, 3, 3)``.
        """
        if not torch.jit.is_scripting():
            self._check_step(x, mean, cov)
        return self.advance(x, mean, cov)

    def advance(
        self, x: Tensor, mean: Tensor, cov: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """:meth:`step` without the input checks (for ``torch.export``)."""
        column = x.reshape(-1, 1)
        # the bias as a column of ones: TorchScript splits addmm into mm + add (other roundings)
        rows = [mean.reshape(-1, 3), cov.reshape(-1, 9), column, self.one.expand_as(column)]
        mean, cov = self._update(torch.cat(rows, -1).mm(self.step_weight), list(x.shape))
        return mean[..., 0], mean[..., 1], mean[..., 2], mean, cov

    def forward(
        self, x: Tensor, mean: Tensor, cov: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Same as :meth:`step`."""
        return self.step(x, mean, cov)

    @torch.jit.export
    def filter(self, xs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Causal estimates over one episode: ``init_state`` on the first sample, then ``step``.

        Equals ``estimate_derivatives(xs, dt, causal=True)`` (same defaults); a scripted module
        runs the loop without Python overhead, which makes it the fast path for long sequences.

        Args:
            xs: samples, shape ``(*batch, T, n)`` with ``T >= 1``.

        Returns:
            ``(position, velocity, acceleration)``, each ``(*batch, T, n)``.
        """
        mean, cov = self.init_state(xs.select(-2, 0))
        states = [mean]
        for t in range(1, xs.shape[-2]):
            _, _, _, mean, cov = self.step(xs.select(-2, t), mean, cov)
            states.append(mean)
        stacked = torch.stack(states, dim=-3)  # (*batch, T, n, 3)
        return stacked[..., 0], stacked[..., 1], stacked[..., 2]

    @torch.jit.unused
    def _check_step(self, x: Tensor, mean: Tensor, cov: Tensor) -> None:
        check_trailing("x", x, tuple(x.shape[-1:]), "(*batch, n)")
        check_trailing("mean", mean, tuple(x.shape) + (3,), f"{tuple(x.shape)} + (3,)")
        check_trailing("cov", cov, tuple(x.shape) + (3, 3), f"{tuple(x.shape)} + (3, 3)")
        if x.dtype != self.transition.dtype:
            raise ValueError(f"x has dtype {x.dtype}, the filter {self.transition.dtype}")
