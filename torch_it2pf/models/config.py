"""Configuration of the GP-IT2PFL model (paper Algorithm 1), validated on construction."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

__all__ = [
    "GPIT2PFLConfig",
    "MEMBERSHIPS",
    "REGRESSORS",
    "DERIVATIVE_MODES",
    "RLS_MODES",
    "RLS_PRIORS",
]

MEMBERSHIPS = ("gp", "type1")
REGRESSORS = ("polynomial", "linear")
DERIVATIVE_MODES = ("causal", "offline")
RLS_MODES = ("local", "global")
RLS_PRIORS = ("fixed", "evidence")
_TERMS = ("za", "zv", "zz")
_REDUCERS = ("exact", "km", "ekm", "soft")


@dataclass
class GPIT2PFLConfig:
    """Hyperparameters of GP-IT2PFL. Equation numbers refer to the paper.

    The defaults ``n_rules = 8``, ``chi = 1.5`` were chosen by leave-one-episode-out
    cross-validation on the four shipped datasets (``trainers/defaults_cv.json``): they lower the
    held-out error against the paper's ``l = 4``, ``chi = 2`` on all four tasks. The paper's
    settings are :meth:`paper`.

    Attributes:
        n_rules: number of fuzzy rules l; ``None`` picks it by subtractive clustering (step 2).
        cluster_radius: subtractive-clustering influence radius (used when ``n_rules is None``).
        chi: FCM exponent of eq 1 (> 1).
        fcm_max_iter: FCM iteration cap.
        fcm_tol: FCM stopping tolerance on the centre change.
        degree: polynomial-operator degree d (eq 9-10).
        terms: which polynomial blocks form Z_i (eq 11): ``za``, ``zv``, ``zz``.
        bias: append a constant column to Z_i (not in the paper; see README).
        regressor: ``polynomial`` (eq 11) or ``linear`` (first-order TSK ablation).
        membership: ``gp`` (eq 15-19) or ``type1`` (LMF = UMF = FCM grade, ablation).
        alpha: confidence coefficient of eq 19.
        sigma_eps: GP observation-noise std of eq 17.
        kernel_outputscale: fixed sigma_kappa^2, or ``None`` to fit it by marginal likelihood.
        kernel_lengthscale: fixed eta_kappa, or ``None`` to fit it by marginal likelihood.
        learn_noise: also fit sigma_eps by marginal likelihood.
        gp_observations: number m of GP observations per rule (eq 17).
        gp_iterations: iterations on the marginal log-likelihood.
        gp_optimizer: ``adam`` (``gp_iterations`` steps, the default and the paper preset) or
            ``lbfgs`` (about 3x faster; it reaches a higher likelihood, which on the shipped data
            drives the kernel variance and so the footprint of uncertainty to nearly zero).
        gp_fit_float32: run the marginal-likelihood iterations (their Cholesky factors and
            inverses, most of a fit's time) in float32 and keep the result in the model's dtype:
            about half the membership fit's time, the same likelihood to about 1e-6 and
            hyperparameters to about 1e-5 relative (``benchmarks/fit.py``); if a float32
            factor fails (an ill-conditioned kernel), the fit runs again in the model's dtype.
            On by default (the default model's predictions move by about 1e-9); off in
            :meth:`paper`.
        beta0: base forgetting factor of eq 14, in (0, 1].
        beta_star: innovation sensitivity of eq 14 (>= 0; 0 gives plain RLS).
        rls_delta: RLS prior covariance scale, P0 = delta * I.
        rls_least_squares: with ``beta_star = 0`` fit the consequents in closed form by weighted
            least squares, the estimate the recursion of eq 12-13 reaches without forgetting
            (:mod:`torch_it2pf.optim._rls_core`; as accurate or more, the default model's
            predictions within about 1e-9 of the recursion's); off in :meth:`paper`, which runs
            eq 12-13 sample by sample.
        rls_prior: ``fixed`` (``P0 = rls_delta I`` for every rule) or ``evidence`` (each rule's
            ``P0 = delta_j I`` with ``delta_j`` in ``[1e-4 rls_delta, rls_delta]`` of largest
            marginal likelihood, :mod:`torch_it2pf.optim.evidence`: a ridge strength chosen
            from the data; needs ``beta_star = 0``).
        rls_mode: ``local`` (one membership-weighted RLS per rule) or ``global`` (one RLS on
            the blended regressor ``[lambda_1 Z, ..., lambda_l Z]``).
        type_reducer: ``exact``, ``km``, ``ekm`` or ``soft`` (eq 21-22).
        temperature: soft type-reducer temperature (output z-score units).
        derivatives: ``causal`` (filter states, streaming-compatible) or ``offline`` (smoothed,
            the paper's forward-difference acceleration) for both fit and predict.
        process_noise: derivative filter white-jerk intensity (z-score units / s^3).
        measurement_noise: derivative filter measurement std (z-score units).
        innovation_gate: the causal derivative filter rejects a sample whose innovation exceeds
            this many standard deviations (:class:`~torch_it2pf.filtering.DerivativeFilter`):
            one glitch in the leader stream cannot throw the prediction off for seconds;
            ``None`` (the paper) takes every sample.
        scale_outputs: z-score the outputs for fitting and undo it on predict.
        input_margin: the consequent inputs (filtered z-scores, velocities, accelerations)
            saturate smoothly beyond their training range widened by this fraction of its
            span (:mod:`torch_it2pf.models.bounds`); ``None`` evaluates the polynomial
            consequents anywhere (the paper).
        output_margin: the type-reduced interval saturates smoothly beyond the training
            output range widened by this fraction of its span; ``None``: unbounded (paper).
        antecedent_weights: one weight per input (in input order) on its z-score in the rule
            antecedents only: FCM (eq 1-5), the grades (eq 6) and the GP memberships (eq 15-19)
            see ``w * z``, the consequents (eq 11) the unweighted ``z``. A weight of 0 leaves an
            input out of the antecedents (it selects no rule but still enters every rule's
            polynomial), a weight above 1 partitions along it more finely; ``None``: every
            weight 1 (the paper). Train configs may name the inputs instead, ``{column name:
            weight}`` with the others 1. See ``docs/design.md``, "Antecedent weights".
        fallback_quantile: the footprint of uncertainty moves the prediction: where the GP
            posterior variance of the firing rules exceeds its level on this quantile of the
            training frames, the interval (and so the crisp output) blends towards the rules'
            training means (:mod:`torch_it2pf.models.fallback`); ``None``: off (the paper).
        seed: seed of FCM initialisation and GP observation sampling.
        dtype: ``float64`` or ``float32``.
        progress: show progress bars while fitting.
    """

    n_rules: int | None = 8
    cluster_radius: float = 0.5
    chi: float = 1.5
    fcm_max_iter: int = 300
    fcm_tol: float = 1e-6
    degree: int = 2
    terms: tuple[str, ...] = _TERMS
    bias: bool = True
    regressor: str = "polynomial"
    membership: str = "gp"
    alpha: float = 1.96
    sigma_eps: float = 0.1
    kernel_outputscale: float | None = None
    kernel_lengthscale: float | None = None
    learn_noise: bool = False
    gp_observations: int = 256
    gp_iterations: int = 100
    gp_optimizer: str = "adam"
    gp_fit_float32: bool = True
    beta0: float = 0.999
    beta_star: float = 0.0
    rls_delta: float = 1e3
    rls_least_squares: bool = True
    rls_prior: str = "fixed"
    rls_mode: str = "local"
    type_reducer: str = "exact"
    temperature: float | None = None
    derivatives: str = "causal"
    process_noise: float = 1000.0
    measurement_noise: float = 0.05
    innovation_gate: float | None = 100.0
    scale_outputs: bool = True
    input_margin: float | None = 0.25
    output_margin: float | None = 0.1
    antecedent_weights: tuple[float, ...] | None = None
    fallback_quantile: float | None = None
    seed: int = 0
    dtype: str = "float64"
    progress: bool = False

    def __post_init__(self) -> None:
        self.terms = tuple(self.terms)
        if self.antecedent_weights is not None:
            self.antecedent_weights = _antecedent_weights(self.antecedent_weights)
        if self.n_rules is not None and self.n_rules < 1:
            raise ValueError(f"n_rules must be >= 1 or None, got {self.n_rules}")
        _positive(
            self,
            "cluster_radius",
            "alpha",
            "sigma_eps",
            "rls_delta",
            "process_noise",
            "measurement_noise",
            "fcm_tol",
        )
        if self.chi <= 1.0:
            raise ValueError(f"chi must be > 1, got {self.chi}")
        if self.degree < 1:
            raise ValueError(f"degree must be >= 1, got {self.degree}")
        if not self.terms or any(t not in _TERMS for t in self.terms):
            raise ValueError(f"terms must be a non-empty subset of {_TERMS}, got {self.terms}")
        _choice(self, "regressor", REGRESSORS)
        _choice(self, "membership", MEMBERSHIPS)
        _choice(self, "type_reducer", _REDUCERS)
        _choice(self, "derivatives", DERIVATIVE_MODES)
        _choice(self, "rls_mode", RLS_MODES)
        _choice(self, "rls_prior", RLS_PRIORS)
        if self.rls_prior == "evidence" and self.beta_star != 0.0:
            raise ValueError(
                f"rls_prior='evidence' needs beta_star = 0 (no forgetting), got {self.beta_star}"
            )
        _choice(self, "gp_optimizer", ("adam", "lbfgs"))
        _choice(self, "dtype", ("float32", "float64"))
        if not 0.0 < self.beta0 <= 1.0:
            raise ValueError(f"beta0 must be in (0, 1], got {self.beta0}")
        if self.beta_star < 0.0:
            raise ValueError(f"beta_star must be >= 0, got {self.beta_star}")
        for name in (
            "kernel_outputscale",
            "kernel_lengthscale",
            "input_margin",
            "output_margin",
            "innovation_gate",
        ):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ValueError(f"{name} must be > 0 or None, got {value}")
        if self.fallback_quantile is not None:
            if not 0.0 < self.fallback_quantile < 1.0:
                raise ValueError(
                    f"fallback_quantile must be in (0, 1) or None, got {self.fallback_quantile}"
                )
            if self.membership != "gp":
                raise ValueError(
                    "fallback_quantile needs the GP membership (its posterior variance drives "
                    f"the fallback); membership is {self.membership!r}"
                )
        if self.type_reducer == "soft" and (self.temperature is None or self.temperature <= 0):
            raise ValueError(f"type_reducer='soft' needs a temperature > 0, got {self.temperature}")
        for name in ("gp_observations", "fcm_max_iter"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.gp_iterations < 0:
            raise ValueError(f"gp_iterations must be >= 0, got {self.gp_iterations}")

    @classmethod
    def paper(cls, **overrides) -> GPIT2PFLConfig:
        """The paper's settings (l = 4 rules, chi = 2, alpha = 1.96, sigma_eps = 0.1), its
        unbounded consequents (no input or output saturation, no innovation gate) and its
        computations as written (float64 GP iterations, RLS sample by sample)."""
        return cls(
            **{
                "n_rules": 4,
                "chi": 2.0,
                "alpha": 1.96,
                "sigma_eps": 0.1,
                "input_margin": None,
                "output_margin": None,
                "innovation_gate": None,
                "gp_fit_float32": False,
                "rls_least_squares": False,
                **overrides,
            }
        )

    @property
    def gate(self) -> float:
        """The derivative filter's innovation gate (``inf`` when off)."""
        return float("inf") if self.innovation_gate is None else float(self.innovation_gate)

    def to_dict(self) -> dict:
        """A JSON-friendly dict (tuples become lists)."""
        out = dataclasses.asdict(self)
        out["terms"] = list(self.terms)
        if self.antecedent_weights is not None:
            out["antecedent_weights"] = list(self.antecedent_weights)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> GPIT2PFLConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown GPIT2PFLConfig fields {unknown}; valid: {sorted(known)}")
        return cls(**data)


def _antecedent_weights(weights: object) -> tuple[float, ...]:
    """``weights`` as a tuple of finite floats >= 0, at least one of them > 0."""
    if isinstance(weights, str) or not hasattr(weights, "__iter__"):
        raise ValueError(f"antecedent_weights must be a list of numbers, got {weights!r}")
    try:
        values = tuple(float(w) for w in weights)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"antecedent_weights must be a list of numbers, got {weights!r}") from None
    bad = [w for w in values if not math.isfinite(w) or w < 0.0]
    if not values or bad:
        raise ValueError(
            f"antecedent_weights must be finite and >= 0 (one per input), got {list(values)}"
        )
    if not any(w > 0.0 for w in values):
        raise ValueError(
            "antecedent_weights are all 0: at least one input must select the rules, got "
            f"{list(values)}"
        )
    return values


def _positive(config: GPIT2PFLConfig, *names: str) -> None:
    for name in names:
        if not getattr(config, name) > 0.0:
            raise ValueError(f"{name} must be > 0, got {getattr(config, name)}")


def _choice(config: GPIT2PFLConfig, name: str, valid: tuple[str, ...]) -> None:
    if getattr(config, name) not in valid:
        raise ValueError(f"{name} must be one of {valid}, got {getattr(config, name)!r}")
