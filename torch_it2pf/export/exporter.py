"""Build, script and save the TorchScript predictor of a fitted model.

``export_model(model, "model.pt")`` writes a file that needs only torch to run:
``torch.jit.load("model.pt")`` in Python or ``torch::jit::load("model.pt")`` in C++ (see
``docs/deployment.md``). The module is compiled by ``torch.jit.script`` (no tracing: the type
reducer, the GP branch and the streaming restart are data-dependent control flow that a trace
would freeze). ``metadata.json`` rides along as an extra file with the model's config and
metadata (``torch.jit.load(path, _extra_files={"metadata.json": ""})``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import cast

import torch
from torch import Tensor, nn

from torch_it2pf.baselines import GPRegressor, NeuralNetworkRegressor
from torch_it2pf.membership.cached_posterior import CachedGPPosterior, exact_variance
from torch_it2pf.models import GPIT2PFL
from torch_it2pf.models.inference import FuzzyInference, low_rank_inference
from torch_it2pf.registry import load_model, model_name

from ._metadata import ExportMetadata, collect_metadata
from .base import Predictor
from .baselines import GPRegressionPredictor, NeuralNetworkPredictor
from .fuzzy import FuzzyPredictor

__all__ = [
    "EXPORTABLE",
    "METADATA_FILE",
    "build_predictor",
    "choose_gp_variance",
    "export_checkpoint",
    "export_metadata",
    "export_model",
    "metadata_of",
    "write_replacing",
]

# bounds a model does not know are infinite by design
_UNBOUNDED = frozenset({"input_lower", "input_upper", "workspace_lower", "workspace_upper"})

_PREDICTORS: tuple[tuple[type, type[Predictor]], ...] = (
    (GPIT2PFL, FuzzyPredictor),
    (NeuralNetworkRegressor, NeuralNetworkPredictor),
    (GPRegressor, GPRegressionPredictor),
)
#: Model classes :func:`build_predictor` accepts (every registry model is one of them).
EXPORTABLE = tuple(model_class for model_class, _ in _PREDICTORS)
_METHODS = ("forward", "init_state", "step")
_DETAIL_METHODS = ("forward_details", "step_details")


def _predictor_class(model: nn.Module) -> type[Predictor]:
    predictor_class = next((p for m, p in _PREDICTORS if isinstance(model, m)), None)
    if predictor_class is None:
        names = ", ".join(m.__name__ for m in EXPORTABLE)
        raise ValueError(f"cannot export a {type(model).__name__}; exportable models: {names}")
    return predictor_class


def export_metadata(model: nn.Module) -> ExportMetadata:
    """What every exported format records about a fitted model and its data.

    Raises:
        ValueError: if the model is not fitted, of a kind that cannot be exported, or its
            metadata is malformed.
    """
    _predictor_class(model)
    if getattr(model, "n_inputs", None) is None:
        raise ValueError(f"{type(model).__name__} is not fitted; fit or load it before export")
    config = model.config
    config = config.to_dict() if hasattr(config, "to_dict") else dataclasses.asdict(config)
    target_range = None
    if isinstance(model, NeuralNetworkRegressor):
        low = model.target_min.tolist()
        target_range = (low, (model.target_min + model.target_span).tolist())
    return collect_metadata(
        model_name(model),
        config,
        dict(model.metadata),
        model.n_inputs,
        model.n_outputs,
        model.dt,
        target_range,
    )


def build_predictor(model: nn.Module) -> Predictor:
    """The eager, scriptable predictor of a fitted model (see :mod:`torch_it2pf.export.base`).

    Raises:
        ValueError: as :func:`export_metadata`.
    """
    return _predictor_class(model)(model, export_metadata(model)).eval()


#: Name of the extra file with the model's config and metadata in an exported file.
METADATA_FILE = "metadata.json"

#: Largest GP-variance error of the default low-rank export at the GP's observation inputs.
LOW_RANK_TOLERANCE = 1e-14
#: Largest firing-bound difference from the exact export, at the observation inputs and at
#: them scaled by 1.5 (a shell just outside the data), for the default to keep the low rank.
LOW_RANK_CHECK = 1e-8


def choose_gp_variance(core: FuzzyInference, low_rank: bool | None) -> int:
    """How an exported inference module evaluates the GP variance (eq 18-19), in place.

    Args:
        core: the module to export (a copy, never the model's own).
        low_rank: None: the low-rank projection (:func:`low_rank_inference` at
            :data:`LOW_RANK_TOLERANCE`) where it pays and its firing bounds agree with the exact
            ones to :data:`LOW_RANK_CHECK` at the GP's observation inputs and at them scaled by
            1.5 (a shell just outside the data), else the exact solve; False: exact; True: low
            rank without the check.

    Returns:
        The rank kept; ``m`` where the exact solve stays, 0 for a type-1 model.

    Raises:
        ValueError: ``low_rank=True`` for a model without GP memberships.
    """
    if not core.use_gp:
        if low_rank:
            raise ValueError("low_rank applies to GP-IT2PFL models with GP memberships")
        return 0
    gp = cast(CachedGPPosterior, core.gp)
    m = int(cast(Tensor, gp.chol).shape[-1])
    if low_rank is False:
        return m
    inputs, inv_lengthscale = cast(Tensor, gp.inputs), cast(Tensor, gp.inv_lengthscale)
    points = inputs[0] / inv_lengthscale[0]  # (m, n) observation inputs, antecedent units w * z
    weights = core.antecedent_weights  # back to z-scores (an input of weight 0: z = 0)
    points = points / torch.where(weights > 0, weights, torch.ones_like(weights))
    points = torch.cat([points, 1.5 * points])
    with torch.no_grad():
        exact = core.firing(points)
        rank = low_rank_inference(core, tolerance=LOW_RANK_TOLERANCE)
        approx = core.firing(points)
    error = max(float((a - b).abs().max()) for a, b in zip(exact, approx, strict=True))
    if low_rank is None and error > LOW_RANK_CHECK:
        exact_variance(gp)
        return m
    return rank


def export_model(
    model: nn.Module,
    path: str | Path,
    *,
    freeze: bool = False,
    low_rank: bool | None = None,
) -> torch.jit.ScriptModule:
    """Scripts the predictor of a fitted model and saves it to ``path``.

    Args:
        model: a fitted registry model (GP-IT2PFL, an ablation, a baseline).
        path: output file, conventionally ``*.pt``.
        freeze: apply ``torch.jit.freeze`` (buffers become constants; the metadata attributes
            and the interface methods are preserved). It brings no measurable gain on the
            streaming step (``benchmarks/streaming.py``), so it is off by default.
        low_rank: how a GP-IT2PFL export evaluates the GP variance
            (:func:`choose_gp_variance`). None (default): by a low-rank projection where it
            is accurate (rank about 50 of 256, the step about 1.6x faster, predictions within
            about 1e-11 of the exact export on data and 1e-9 three standard deviations out;
            ``benchmarks/SPEED.md``), else exactly; False: exactly (the eager model's numbers
            to rounding); True: low rank without the check.

    Returns:
        The scripted module (as saved).

    Raises:
        ValueError: the model holds NaN or inf values; nothing is written. The file is written
            to a temporary sibling and renamed into place, so a failed export leaves no file.
    """
    predictor = build_predictor(model)
    if isinstance(predictor, FuzzyPredictor):
        choose_gp_variance(cast(FuzzyInference, predictor.core), low_rank)
    elif low_rank:
        raise ValueError("low_rank applies to GP-IT2PFL models with GP memberships")
    # a deployed module computes no gradients: outputs of its steps must not require grad
    predictor.requires_grad_(False)
    bad = sorted(
        name
        for name, t in predictor.state_dict().items()
        if t.is_floating_point()
        and (
            bool(torch.isnan(t).any())
            or (name not in _UNBOUNDED and not bool(torch.isfinite(t).all()))
        )
    )
    if bad:
        raise ValueError(f"the model's tensor(s) {bad} hold NaN or inf; refusing to export it")
    scripted = torch.jit.script(predictor)
    if freeze:
        methods = _METHODS + (_DETAIL_METHODS if isinstance(predictor, FuzzyPredictor) else ())
        attributes = [*Predictor.__annotations__, *type(predictor).METADATA_ATTRIBUTES]
        buffers = [name for name, _ in predictor.named_buffers() if "." not in name]
        scripted = torch.jit.freeze(scripted, preserved_attrs=[*methods[1:], *attributes, *buffers])
    extra = {METADATA_FILE: predictor.metadata_json.encode()}
    write_replacing(lambda temp: torch.jit.save(scripted, str(temp), _extra_files=extra), path)
    return scripted


def write_replacing(write: Callable[[Path], object], path: str | Path) -> Path:
    """Runs ``write(temporary sibling of path)`` and renames the result to ``path``, so a failed
    write leaves no file and an earlier one untouched; the temporary name keeps the suffix."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        write(temp)
        os.replace(temp, path)
    finally:
        temp.unlink(missing_ok=True)
    return path


def export_checkpoint(
    checkpoint: str | Path,
    path: str | Path,
    *,
    freeze: bool = False,
    low_rank: bool | None = None,
) -> torch.jit.ScriptModule:
    """Loads a checkpoint written by a model's ``save`` and exports it (see :func:`export_model`).

    Raises:
        torch_it2pf._checkpoint.CheckpointError: if the checkpoint cannot be read.
    """
    return export_model(load_model(checkpoint), path, freeze=freeze, low_rank=low_rank)


def metadata_of(path: str | Path) -> dict:
    """The ``metadata.json`` saved with an exported file (model name, config, metadata)."""
    extra = {METADATA_FILE: ""}
    torch.jit.load(str(path), _extra_files=extra)
    return json.loads(extra[METADATA_FILE])
