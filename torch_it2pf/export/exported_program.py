"""GP-IT2PFL's streaming step as a ``torch.export`` ``ExportedProgram``: the second format.

TorchScript (:mod:`torch_it2pf.export.fuzzy`) stays the mission's format; this one is for
runtimes built on ``torch.export`` (``torch.export.load``, AOTInductor packages). The program is
the same inference module, :class:`~torch_it2pf.models.FuzzyInference`, around one batch-``B``
step with static shapes and no data-dependent branches:

    (x_t (B, n), mean (B, n, 3), cov (B, n, 3, 3), started (B,) bool)
        -> (y, y_l, y_r (B, p), lower, upper (B, l), mean, cov)

A stream that has not started (``started`` False) restarts its filter on ``x_t``, as the
TorchScript ``step`` does; the inputs are not validated (the TorchScript predictor's checks need
data-dependent control flow), so feed finite ``x_t`` of the model's dtype. The state is the
TorchScript predictor's, ``started`` is True after the first step.

:func:`compile_package` compiles the program ahead of time with AOTInductor (a C++ compiler is
needed to compile, only torch to load: :func:`load_package`); Inductor fuses the step's small
elementwise operations, which is where TorchScript spends most of its time at batch 1
(``benchmarks/streaming.py``).
"""

from __future__ import annotations

import copy
from pathlib import Path

import torch
from torch import Tensor, nn

from torch_it2pf.models.inference import low_rank_inference

__all__ = ["StreamingStep", "compile_package", "export_program", "load_package"]


class StreamingStep(nn.Module):
    """One streaming step of an inference module, exportable (see the module docstring).

    Args:
        core: a :class:`~torch_it2pf.models.FuzzyInference` (e.g. ``model.inference()``).
    """

    def __init__(self, core: nn.Module) -> None:
        super().__init__()
        self.core = core

    def forward(
        self, x_t: Tensor, mean: Tensor, cov: Tensor, started: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        core = self.core
        z = (x_t - core.input_mean) / core.input_std
        _, _, _, stepped_mean, stepped_cov = core.derivative_filter.advance(z, mean, cov)
        first_mean, first_cov = core.derivative_filter.start(z)
        mean = torch.where(started.reshape(-1, 1, 1), stepped_mean, first_mean)
        cov = torch.where(started.reshape(-1, 1, 1, 1), stepped_cov, first_cov)
        y, y_l, y_r, lower, upper, _ = core._rows(mean)
        return y, y_l, y_r, lower, upper, mean, cov


def export_program(
    model,
    path: str | Path | None = None,
    *,
    batch: int = 1,
    low_rank: bool = False,
    probes: Tensor | None = None,
    tolerance: float = 1e-12,
) -> torch.export.ExportedProgram:
    """``torch.export`` of a fitted GP-IT2PFL's batch-``batch`` streaming step.

    Args:
        model: a fitted :class:`~torch_it2pf.models.GPIT2PFL`.
        path: where to ``torch.export.save`` the program (``.pt2``), or None.
        batch: the static number of streams ``B``.
        low_rank: export with the opt-in low-rank GP variance
            (:func:`~torch_it2pf.models.inference.low_rank_inference`).
        probes: ``(M, n)`` filtered z-scores the low rank is fitted on (default the GP's
            observation inputs).
        tolerance: the low-rank variance tolerance at the probes.

    Returns:
        The program; ``program.module()(x_t, mean, cov, started)`` runs it.
    """
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    core = copy.deepcopy(model.inference())  # the low-rank option must not change the model
    if low_rank:
        low_rank_inference(core, probes, tolerance)
    mean, cov, started = core.init_state(batch)
    example = (mean.new_zeros(batch, core.n_inputs), mean, cov, started)
    with torch.no_grad():
        program = torch.export.export(StreamingStep(core).eval(), example)
    if path is not None:
        torch.export.save(program, str(path))
    return program


def compile_package(program: torch.export.ExportedProgram, path: str | Path) -> Path:
    """AOTInductor package (``.pt2``) of ``program`` at ``path`` (about a minute on a CPU)."""
    return Path(torch._inductor.aoti_compile_and_package(program, package_path=str(path)))


def load_package(path: str | Path):
    """The compiled step of :func:`compile_package`: ``step(x_t, mean, cov, started)`` returns
    the program's outputs as a list."""
    return torch._inductor.aoti_load_package(str(path))
