"""Parity of an exported predictor with the eager model it came from.

The reference is the eager model run one sequence at a time, ``predict(x[b], dt, causal=True)``
for GP-IT2PFL (derivative filter restarted at the start of each sequence) and ``predict(x[b], dt)``
for the baselines; :func:`check_parity` compares the exported ``forward`` and a ``step`` loop with
it, :func:`check_step_parity` the ``step`` loop of an export that has no batch ``forward``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["check_parity", "check_step_parity", "eager_forward", "probe_inputs"]


@torch.no_grad()
def eager_forward(model: nn.Module, x: Tensor) -> Tensor:
    """The eager predictions ``(B, T, p)`` an export must reproduce for ``x (B, T, n)``."""
    if x.dim() != 3:
        raise ValueError(f"x must be (B, T, n), got shape {tuple(x.shape)}")
    return torch.stack([model.predict(seq, model.dt, causal=True) for seq in x])


def probe_inputs(model: nn.Module, batch: int = 2, steps: int = 200, seed: int = 0) -> Tensor:
    """Smooth random trajectories ``(batch, steps, n)`` in the region the model was fitted on.

    Each column is the training mean plus its standard deviation times a seeded sum of three
    sinusoids of 0.2-2 Hz (amplitude up to about 1.5), in the model's dtype.
    """
    scaler = getattr(model, "input_scaler", None)
    if scaler is not None:
        mean, std = scaler.mean, scaler.std
    else:
        n = model.n_inputs
        mean, std = model.feature_mean[:n], model.feature_std[:n]
    generator = torch.Generator().manual_seed(seed)
    n = mean.shape[0]
    time = torch.arange(steps, dtype=torch.float64) * model.dt
    freq = 0.2 + 1.8 * torch.rand(batch, 1, n, 3, generator=generator, dtype=torch.float64)
    phase = 6.283185307179586 * torch.rand(batch, 1, n, 3, generator=generator, dtype=torch.float64)
    waves = torch.sin(6.283185307179586 * freq * time.reshape(1, -1, 1, 1) + phase).sum(-1)
    return (mean + std * 0.5 * waves.to(mean.dtype)).to(mean.dtype)


def _streamed(exported, x: Tensor) -> Tensor:
    """``init_state`` then ``step`` over the ``T`` samples of ``x (B, T, n)``: ``(B, T, p)``."""
    state = exported.init_state(x.shape[0])
    steps = []
    for t in range(x.shape[1]):
        y_t, state = exported.step(x[:, t], state)
        steps.append(y_t)
    return torch.stack(steps, dim=1)


@torch.no_grad()
def check_parity(model: nn.Module, exported: torch.jit.ScriptModule, x: Tensor) -> dict[str, float]:
    """Largest absolute deviation of the export from the eager model on ``x (B, T, n)``.

    Returns:
        ``{"forward": ..., "step": ...}``: max |exported - eager| over all outputs, for the batch
        ``forward`` and for ``init_state`` + ``step`` over the ``T`` samples.
    """
    reference = eager_forward(model, x)
    return {
        "forward": float((exported(x) - reference).abs().max()),
        "step": float((_streamed(exported, x) - reference).abs().max()),
    }


@torch.no_grad()
def check_step_parity(model: nn.Module, exported, x: Tensor) -> dict[str, float]:
    """:func:`check_parity` for an export that only steps (``init_state`` / ``step``, e.g. a
    :class:`~torch_it2pf.export.exported_program.CompiledStep`): ``{"step": ...}``."""
    reference = eager_forward(model, x)
    return {"step": float((_streamed(exported, x) - reference).abs().max())}
