"""Ablations of GP-IT2PFL (Table I extensions): each is a GPIT2PFL config with one part removed.

* ``type1_pfl``: type-1 polynomial fuzzy, no footprint of uncertainty (LMF = UMF = FCM grade);
* ``it2pfl_no_cross``: IT2 without the cross-polynomial terms <z,a>, <z,v> (only <z,z>, eq 10);
* ``linear_tsk``: first-order (linear) type-1 TSK, consequents on ``[z, 1]``.
"""

from __future__ import annotations

from torch_it2pf.models import GPIT2PFLConfig

__all__ = ["ABLATIONS", "ablation_config", "ablation_name"]

ABLATIONS: dict[str, dict] = {
    "type1_pfl": {"membership": "type1"},
    "it2pfl_no_cross": {"terms": ("zz",)},
    "linear_tsk": {"regressor": "linear", "membership": "type1"},
}


def ablation_config(name: str, **overrides: object) -> GPIT2PFLConfig:
    """The config of ablation ``name``, with further field ``overrides``."""
    if name not in ABLATIONS:
        raise ValueError(f"unknown ablation {name!r}; valid: {sorted(ABLATIONS)}")
    return GPIT2PFLConfig(**{**ABLATIONS[name], **overrides})


def ablation_name(config: GPIT2PFLConfig) -> str:
    """The ablation a config is (its name), or ``"gp_it2pfl"`` for the full model."""
    # Most specific first: linear_tsk is also type-1.
    for name, fields in sorted(ABLATIONS.items(), key=lambda item: -len(item[1])):
        if all(getattr(config, key) == value for key, value in fields.items()):
            return name
    return "gp_it2pfl"
