"""GP-IT2PFL's streaming step as a ``torch.export`` program and an AOTInductor package.

TorchScript (:mod:`torch_it2pf.export.fuzzy`) stays the mission's format; these are for
runtimes built on ``torch.export`` and for the fastest batch-1 step (``benchmarks/SPEED.md``).
The program is the same inference module, :class:`~torch_it2pf.models.FuzzyInference`, around
one batch-``B`` step with static shapes and no data-dependent branches:

    (x_t (B, n), mean (B, n, 3), cov (B, n, 3, 3), started (B,) bool)
        -> (y, y_l, y_r (B, p), lower, upper (B, l), mean, cov)

The exact and the soft type reducer export (KM and EKM iterate a data-dependent number of
times: TorchScript only). A stream that has not started (``started`` False) restarts its filter
on ``x_t``, as the TorchScript ``step`` does; the inputs are not validated (the TorchScript
predictor's checks need data-dependent control flow), so feed finite ``x_t`` of the model's
dtype. The state is the TorchScript predictor's, ``started`` is True after the first step.

:func:`export_program` saves the program (``torch.export.load`` reads it) and
:func:`export_package` compiles it ahead of time with AOTInductor into a package (a C++
compiler is needed to compile, only torch to load). Inductor fuses the step's small elementwise
operations, which is where TorchScript spends most of its time at batch 1. Both files carry the
metadata of the TorchScript export as one JSON string (:func:`step_metadata`): the program as
its extra file ``metadata.json``, the package under the key ``torch_it2pf`` of its AOTInductor
metadata (C++: ``AOTIModelPackageLoader::get_metadata()``). :func:`load_program` and
:func:`load_package` give both the TorchScript predictor's ``init_state`` / ``step`` in Python,
:func:`load_exported` any of the three formats (what ``it2pf-assist --exported`` reads).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import zipfile
from pathlib import Path
from typing import cast

import torch
from torch import Tensor, nn

from torch_it2pf.models.inference import FuzzyInference, low_rank_inference

from .exporter import METADATA_FILE, choose_gp_variance, export_metadata, write_replacing

__all__ = [
    "METADATA_KEY",
    "CompiledStep",
    "StreamingStep",
    "compile_package",
    "export_package",
    "export_program",
    "load_exported",
    "load_package",
    "load_program",
    "step_metadata",
]

#: Key of the JSON metadata in the package's AOTInductor metadata (the program keeps it in its
#: extra file :data:`~torch_it2pf.export.exporter.METADATA_FILE`, as the TorchScript file does).
METADATA_KEY = "torch_it2pf"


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


def step_metadata(model, core: FuzzyInference, batch: int, rank: int) -> dict:
    """What the program and the package record (JSON-friendly): the TorchScript export's
    metadata (:class:`~torch_it2pf.export._metadata.ExportMetadata`; unknown bounds as null,
    ``source`` the model's name, config and metadata) plus the step's layout and what a safety
    monitor reads (input z-score, output scale, rule centres ``(l, n)`` and the antecedent
    weights ``(n,)`` they are in, ``chi``).

    Args:
        model: the fitted model.
        core: its exported inference module (a :class:`~torch_it2pf.models.FuzzyInference`).
        batch: the static number of streams ``B``.
        rank: the GP variance's rank (``m``: exact, 0: type-1).
    """
    meta = dataclasses.asdict(export_metadata(model))
    for name in ("input_lower", "input_upper", "workspace_lower", "workspace_upper"):
        meta[name] = [value if math.isfinite(value) else None for value in meta[name]]
    meta["source"] = json.loads(meta.pop("source_json"))
    m = int(cast(Tensor, core.gp.chol).shape[-1]) if core.use_gp else 0
    variance = "exact" if rank == m else f"low-rank, r = {rank} of m = {m}"
    return {
        **meta,
        "torch_version": torch.__version__,
        "dt": float(model.dt),
        "batch": batch,
        "n_inputs": int(model.n_inputs),
        "n_outputs": int(model.n_outputs),
        "n_rules": int(core.n_rules),
        "dtype_name": str(core.input_mean.dtype).removeprefix("torch."),
        "gp_variance": variance if core.use_gp else "none (type-1 memberships)",
        # what a safety monitor reads (the TorchScript predictor's buffers of these names)
        "input_mean": core.input_mean.tolist(),
        "input_std": core.input_std.tolist(),
        "output_shift": core.output_shift.tolist(),
        "output_scale": core.output_scale.tolist(),
        "centers": core.centers.tolist(),
        "antecedent_weights": core.antecedent_weights.tolist(),
        "chi": float(core.chi),
        "inputs": ["x_t (B, n)", "mean (B, n, 3)", "cov (B, n, 3, 3)", "started (B,) bool"],
        "outputs": [
            "y (B, p)",
            "y_l (B, p)",
            "y_r (B, p)",
            "lower (B, l)",
            "upper (B, l)",
            "mean (B, n, 3)",
            "cov (B, n, 3, 3)",
        ],
    }


def _program(
    model,
    batch: int,
    low_rank: bool | None,
    probes: Tensor | None = None,
    tolerance: float = 1e-12,
) -> tuple[torch.export.ExportedProgram, dict]:
    """The step's program and its :func:`step_metadata` (arguments as :func:`export_program`)."""
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    reducer = model.config.type_reducer
    if reducer not in ("exact", "soft"):
        raise ValueError(
            f"the torch.export formats need a type reducer without data-dependent iterations "
            f"(exact or soft); this model uses {reducer!r}: export it as TorchScript"
        )
    core = copy.deepcopy(model.inference())  # the low-rank option must not change the model
    if low_rank and probes is not None:
        rank = low_rank_inference(core, probes, tolerance)
    else:
        rank = choose_gp_variance(core, low_rank)
    mean, cov, started = core.init_state(batch)
    example = (mean.new_zeros(batch, core.n_inputs), mean, cov, started)
    with torch.no_grad():
        program = torch.export.export(StreamingStep(core).eval(), example)
    return program, step_metadata(model, core, batch, rank)


def export_program(
    model,
    path: str | Path | None = None,
    *,
    batch: int = 1,
    low_rank: bool | None = None,
    probes: Tensor | None = None,
    tolerance: float = 1e-12,
) -> torch.export.ExportedProgram:
    """``torch.export`` of a fitted GP-IT2PFL's batch-``batch`` streaming step.

    Args:
        model: a fitted :class:`~torch_it2pf.models.GPIT2PFL` (or ablation).
        path: where to ``torch.export.save`` the program (``.pt2``) with its metadata, or None.
        batch: the static number of streams ``B``.
        low_rank: the GP variance, as for the TorchScript export
            (:func:`~torch_it2pf.export.exporter.choose_gp_variance`; default: low rank where
            it is accurate).
        probes: with ``low_rank=True``: ``(M, n)`` filtered z-scores the low rank is fitted on
            (:func:`~torch_it2pf.models.inference.low_rank_inference`), at ``tolerance``.
        tolerance: the low-rank variance tolerance at ``probes``.

    Returns:
        The program; ``program.module()(x_t, mean, cov, started)`` runs it.
    """
    program, metadata = _program(model, batch, low_rank, probes, tolerance)
    if path is not None:
        extra = {METADATA_FILE: json.dumps(metadata)}
        write_replacing(lambda temp: torch.export.save(program, str(temp), extra_files=extra), path)
    return program


def compile_package(
    program: torch.export.ExportedProgram, path: str | Path, metadata: dict
) -> Path:
    """AOTInductor package (``.pt2``) of ``program`` at ``path`` (13-19 s on a 2-core CPU),
    with ``metadata`` (:func:`step_metadata`) as JSON under :data:`METADATA_KEY`."""
    configs = {"aot_inductor.metadata": {METADATA_KEY: json.dumps(metadata)}}
    return write_replacing(
        lambda temp: torch._inductor.aoti_compile_and_package(
            program, package_path=str(temp), inductor_configs=configs
        ),
        path,
    )


def export_package(
    model, path: str | Path, *, batch: int = 1, low_rank: bool | None = None
) -> Path:
    """AOTInductor package of a fitted GP-IT2PFL's streaming step with its metadata
    (:func:`export_program`, then :func:`compile_package`); ``low_rank`` as there."""
    program, metadata = _program(model, batch, low_rank)
    return compile_package(program, path, metadata)


class CompiledStep:
    """A saved streaming step (program or package) with the TorchScript predictor's streaming
    interface: ``init_state(batch)``, ``step(x_t, state) -> (y_t, state)`` and
    ``step_details(x_t, state) -> (y_t, y_l, y_r, lower, upper, state)``; ``metadata`` is the
    file's :func:`step_metadata`. The batch is the file's static ``B``.

    Args:
        call: ``call(x_t, mean, cov, started)`` returning the program's seven outputs.
        metadata: the file's metadata.
        kind: ``"program"`` or ``"aoti"``.
    """

    def __init__(self, call, metadata: dict, kind: str) -> None:
        self.call = call
        self.metadata = metadata
        self.kind = kind
        self.batch = int(metadata["batch"])
        self.n_inputs = int(metadata["n_inputs"])
        self.dtype = getattr(torch, metadata["dtype_name"])

    def init_state(self, batch: int) -> tuple[Tensor, Tensor, Tensor]:
        """State of ``batch`` streams (the file's ``B``) before their first sample."""
        if batch != self.batch:
            raise ValueError(f"this file steps batch {self.batch} (static), not {batch}")
        n = self.n_inputs
        return (
            torch.zeros(batch, n, 3, dtype=self.dtype),
            torch.zeros(batch, n, 3, 3, dtype=self.dtype),
            torch.zeros(batch, dtype=torch.bool),
        )

    def step_details(
        self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, tuple[Tensor, Tensor, Tensor]]:
        """One step: ``(y_t, y_l, y_r)`` ``(B, p)``, ``(lower, upper)`` ``(B, l)``, the state."""
        y, y_l, y_r, lower, upper, mean, cov = self.call(x_t, *state)
        return y, y_l, y_r, lower, upper, (mean, cov, torch.ones_like(state[2]))

    def step(
        self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]
    ) -> tuple[Tensor, tuple[Tensor, Tensor, Tensor]]:
        """One streaming step ``x_t (B, n) -> y_t (B, p)``."""
        out = self.step_details(x_t, state)
        return out[0], out[5]


def load_program(path: str | Path) -> CompiledStep:
    """The program saved by :func:`export_program`, ready to step.

    Raises:
        ValueError: the file carries no torch-it2pf metadata.
    """
    extra = {METADATA_FILE: ""}
    program = torch.export.load(str(path), extra_files=extra)
    if not extra[METADATA_FILE]:
        raise ValueError(f"{path} has no {METADATA_FILE}; write it with export_program")
    return CompiledStep(program.module(), json.loads(extra[METADATA_FILE]), "program")


def load_package(path: str | Path) -> CompiledStep:
    """The package of :func:`export_package` (or :func:`compile_package`), ready to step.

    Raises:
        ValueError: the package carries no torch-it2pf metadata.
    """
    compiled = torch._inductor.aoti_load_package(str(path))
    metadata = compiled.get_metadata()
    if METADATA_KEY not in metadata:
        raise ValueError(f"{path} has no {METADATA_KEY!r} metadata; write it with export_package")
    return CompiledStep(compiled, json.loads(metadata[METADATA_KEY]), "aoti")


def load_exported(path: str | Path) -> torch.jit.ScriptModule | CompiledStep:
    """Any file ``it2pf-export`` writes: a TorchScript module (``torch.jit.load``), a program
    (:func:`load_program`) or a package (:func:`load_package`), told apart by their contents.

    Raises:
        ValueError: ``path`` is none of them.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            entries = {"/".join(name.split("/")[1:3]) for name in archive.namelist()}
    except (zipfile.BadZipFile, IsADirectoryError) as err:
        raise ValueError(f"{path} is not a file it2pf-export writes: {err}") from err
    if any(entry.startswith("data/aotinductor") for entry in entries):
        return load_package(path)
    if "models/model.json" in entries:
        return load_program(path)
    if any(entry.startswith("code/") for entry in entries):
        return torch.jit.load(str(path))
    raise ValueError(
        f"{path} is neither a TorchScript file nor a torch.export program or AOTInductor package"
    )
