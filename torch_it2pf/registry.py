"""Every model of the toolkit by name: build one, or load any checkpoint by its recorded kind.

Names: ``gp_it2pfl`` (the paper's model), the ablations ``type1_pfl``, ``it2pfl_no_cross`` and
``linear_tsk`` (:mod:`torch_it2pf.baselines.ablations`), and the Table I baselines
``neural_network`` and ``gp_regression``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from torch import nn

from torch_it2pf._checkpoint import load_checkpoint
from torch_it2pf.baselines import (
    GPRegressor,
    GPRegressorConfig,
    NeuralNetworkConfig,
    NeuralNetworkRegressor,
)
from torch_it2pf.baselines.ablations import ABLATIONS, ablation_config, ablation_name
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig

__all__ = ["MODEL_NAMES", "config_class", "load_model", "make_model", "model_name"]

_BASELINES = {
    "neural_network": (NeuralNetworkRegressor, NeuralNetworkConfig),
    "gp_regression": (GPRegressor, GPRegressorConfig),
}
MODEL_NAMES = ("gp_it2pfl", *ABLATIONS, *_BASELINES)


def config_class(name: str) -> type:
    """The config dataclass of model ``name``."""
    _check_name(name)
    return _BASELINES[name][1] if name in _BASELINES else GPIT2PFLConfig


def make_model(name: str, **overrides: object) -> nn.Module:
    """An unfitted model by name, its config fields overridden by ``overrides``.

    Raises:
        ValueError: on an unknown name (listing the valid ones) or an invalid config field.
    """
    _check_name(name)
    if name in _BASELINES:
        model_class, config_type = _BASELINES[name]
        known = {f.name for f in dataclasses.fields(config_type)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(
                f"unknown {config_type.__name__} fields {unknown}; valid: {sorted(known)}"
            )
        return model_class(config_type(**overrides))
    if name == "gp_it2pfl":
        return GPIT2PFL(GPIT2PFLConfig.from_dict(dict(overrides)))
    return GPIT2PFL(ablation_config(name, **overrides))


def model_name(model: nn.Module) -> str:
    """The registry name of a model instance (ablations are recognised from their config)."""
    if isinstance(model, GPIT2PFL):
        return ablation_name(model.config)
    return model.kind


def load_model(path: str | Path) -> nn.Module:
    """Loads any checkpoint written by a model's ``save``, dispatching on its recorded kind."""
    kind, _, _, _ = load_checkpoint(path)
    if kind == GPIT2PFL.kind:
        return GPIT2PFL.load(path)
    if kind in _BASELINES:
        return _BASELINES[kind][0].load(path)
    raise ValueError(f"checkpoint {path} holds an unknown model kind {kind!r}")


def _check_name(name: str) -> None:
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r}; valid models: {', '.join(MODEL_NAMES)}")
