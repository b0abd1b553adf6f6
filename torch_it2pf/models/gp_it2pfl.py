"""GP-IT2PFL: Gaussian-process interval type-2 polynomial fuzzy learning (paper Algorithm 1).

``fit`` runs Algorithm 1: z-score the leader-limb inputs (step 1), pick the rule count by
subtractive clustering or take it from the config, fuzzy c-means on the filtered z-scores (eq 1-6),
UKF derivatives per episode (eq 7), the polynomial regressor Z_i (eq 8-11), membership-weighted
RLS with a dynamic forgetting factor for every rule's consequent H^j (eq 12-14), and the GP
membership functions (eq 15-19). ``predict`` evaluates the rules, reduces the firing intervals
(eq 21-22) and returns the crisp output (eq 23). ``step`` is the same computation one sample at a
time with causal derivatives, for a control loop.

Choices the paper leaves open (see README, "Deviations"):

* outputs are z-scored as well and the scaling is undone on predict (``scale_outputs``);
* the RLS weight of a sample for rule j is its FCM grade (eq 6) at the filtered input;
* the derivative filter restarts at every episode boundary, the RLS continues (one model);
* an optional constant column in Z_i (``bias``);
* bounded extrapolation (``input_margin``, ``output_margin``, :mod:`torch_it2pf.models.bounds`).

All inference runs through one scriptable module, :class:`~torch_it2pf.models.FuzzyInference`,
built from the fitted state (and rebuilt whenever a parameter or buffer changes): ``predict``,
``step``, the exported predictor and tuning (with differentiable substitutes for its buffers).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Self

import torch
from torch import Tensor, nn
from torch.func import functional_call
from tqdm.auto import tqdm

from torch_it2pf._checkpoint import restore_module, save_checkpoint
from torch_it2pf._validation import (
    as_float_tensor,
    check_batch_size,
    check_matrix,
    resolve_dtype,
    validate_fit_data,
    validate_predict_data,
)
from torch_it2pf.clustering import ZScore, fuzzy_c_means, subtractive_clustering
from torch_it2pf.membership import GPMembership
from torch_it2pf.models.bounds import support_bounds
from torch_it2pf.models.config import GPIT2PFLConfig
from torch_it2pf.models.fallback import fallback_statistics, training_rows, uncertainty
from torch_it2pf.models.inference import FuzzyInference, inference_tensors
from torch_it2pf.models.kinematics import Kinematics, kinematics
from torch_it2pf.optim import RLSDFF, RLSDFFOptimizer, RLSState, global_regressor, split_global
from torch_it2pf.optim.evidence import evidence_prior_scale
from torch_it2pf.polynomial import linear_regressor, polynomial_regressor_core
from torch_it2pf.protocol import Prediction
from torch_it2pf.type_reduction import TypeReducer

__all__ = ["GPIT2PFL", "Prediction", "StreamState"]

_RLS_CHUNK = 2000


class StreamState(NamedTuple):
    """Explicit streaming state: derivative-filter mean ``(B, n, 3)`` and cov ``(B, n, 3, 3)``,
    and ``started`` ``(B,)`` (False until a stream has seen its first sample)."""

    mean: Tensor
    cov: Tensor
    started: Tensor


class GPIT2PFL(nn.Module):
    """The GP-IT2PFL regressor: leader-limb samples ``x (N, n)`` to assisted-limb ``y (N, p)``.

    Args:
        config: hyperparameters; defaults to :class:`GPIT2PFLConfig()`.
    """

    kind = "gp_it2pfl"
    has_interval = True

    def __init__(self, config: GPIT2PFLConfig | None = None) -> None:
        super().__init__()
        self.config = GPIT2PFLConfig() if config is None else config
        if not isinstance(self.config, GPIT2PFLConfig):
            raise ValueError(f"config must be a GPIT2PFLConfig, got {type(config).__name__}")
        self.dtype_ = resolve_dtype(self.config.dtype)
        self.n_inputs: int | None = None
        self.n_outputs: int | None = None
        self.dt: float | None = None
        #: JSON-serialisable facts about the data (feature names, fps, workspace bounds); saved
        #: with the checkpoint and carried into exported modules.
        self.metadata: dict = {}
        # The inference module and the (id, version) of every tensor it was built from; kept
        # out of the module tree, so it is neither saved nor counted twice.
        object.__setattr__(self, "_core", None)
        object.__setattr__(self, "_core_key", None)

    # ------------------------------------------------------------------ structure
    def n_regressors(self, n: int) -> int:
        """Width D of the regressor Z_i for ``n`` inputs."""
        cfg = self.config
        width = n if cfg.regressor == "linear" else len(cfg.terms) * n * n
        return width + int(cfg.bias)

    def _allocate(self, n: int, p: int, l: int, m: int, dt: float) -> None:
        cfg, dtype = self.config, self.dtype_
        self.n_inputs, self.n_outputs, self.dt = n, p, dt
        self.input_scaler = ZScore(n, dtype=dtype)
        self.register_buffer("output_mean", torch.zeros(p, dtype=dtype))
        self.register_buffer("output_std", torch.ones(p, dtype=dtype))
        # training support of the consequent inputs (rows: position, velocity, acceleration) and
        # of the normalised outputs, with their saturation margins (models/bounds.py)
        self.register_buffer("support_lower", torch.zeros(3, n, dtype=dtype))
        self.register_buffer("support_upper", torch.zeros(3, n, dtype=dtype))
        self.register_buffer("support_margin", torch.ones(3, n, dtype=dtype))
        self.register_buffer("output_lower", torch.zeros(p, dtype=dtype))
        self.register_buffer("output_upper", torch.zeros(p, dtype=dtype))
        self.register_buffer("output_margin", torch.ones(p, dtype=dtype))
        if cfg.antecedent_weights is not None:  # checked against n by _weighted
            weights = torch.tensor(cfg.antecedent_weights, dtype=dtype)
            self.register_buffer("antecedent_weights", weights)
        if cfg.fallback_quantile is not None:  # models/fallback.py: c_j and u_q
            self.register_buffer("fallback_means", torch.zeros(l, p, dtype=dtype))
            self.register_buffer("fallback_reference", torch.zeros((), dtype=dtype))
        self.membership = GPMembership(
            torch.zeros(l, n, dtype=dtype),
            cfg.chi,
            alpha=cfg.alpha,
            outputscale=cfg.kernel_outputscale or 0.01,
            lengthscale=cfg.kernel_lengthscale or 0.5,
            noise_std=cfg.sigma_eps,
            n_observations=m,
        )
        width = self.n_regressors(n)
        rls_rules, rls_width = (1, l * width) if cfg.rls_mode == "global" else (l, width)
        self.rls = RLSDFF(
            rls_rules,
            rls_width,
            p,
            beta0=cfg.beta0,
            beta_star=cfg.beta_star,
            delta=cfg.rls_delta,
            least_squares=cfg.rls_least_squares,
            dtype=dtype,
        )
        self.type_reducer = TypeReducer(cfg.type_reducer, cfg.temperature)
        if self.type_reducer.raw_temperature is not None:  # re-made, not moved: .to() cannot
            raw = self.type_reducer.raw_temperature.detach().to(dtype)  # swap fake tensors
            self.type_reducer.raw_temperature = nn.Parameter(raw)

    @property
    def n_rules(self) -> int:
        self._require_fitted()
        return self.membership.n_rules

    def _require_fitted(self) -> None:
        if self.n_inputs is None:
            raise RuntimeError("GPIT2PFL is not fitted; call fit() first")

    # ------------------------------------------------------------------ features
    def _kinematics(self, z: Tensor, dt: float, episodes: Tensor, causal: bool) -> Kinematics:
        cfg = self.config
        return kinematics(
            z,
            dt,
            episodes,
            causal=causal,
            process_noise=cfg.process_noise,
            measurement_noise=cfg.measurement_noise,
            gate=cfg.gate,
        )

    def regressor(self, kin: Kinematics) -> Tensor:
        """Z_i of eq 11 (or ``[z, 1]`` for the linear ablation), ``(N, D)``."""
        cfg = self.config
        if cfg.regressor == "linear":
            return linear_regressor(kin.position, bias=cfg.bias)
        return polynomial_regressor_core(
            kin.position, kin.velocity, kin.acceleration, cfg.degree, cfg.bias, list(cfg.terms)
        )

    def antecedent(self, z: Tensor) -> Tensor:
        """z-scores ``(N, n)`` as the rule antecedents see them: ``w * z`` with the config's
        ``antecedent_weights`` (``z`` itself without them). FCM centres and GP observations
        live in this space."""
        if self.config.antecedent_weights is None:
            return z
        return z * self.get_buffer("antecedent_weights")

    def firing_interval(
        self, z_filtered: Tensor, refactorize: bool = False
    ) -> tuple[Tensor, Tensor]:
        """LMF and UMF ``(N, l)`` at filtered z-scores (eq 19); equal for the type-1 ablation."""
        a = self.antecedent(z_filtered)
        if self.config.membership == "type1":
            grade = self.membership.prior(a)
            return grade, grade
        return self.membership(a, refactorize=refactorize)

    def grades(self, z_filtered: Tensor) -> Tensor:
        """Type-1 FCM grades ``(N, l)`` at filtered z-scores (eq 6): the RLS weights."""
        return self.membership.prior(self.antecedent(z_filtered))

    # ------------------------------------------------------------------ fitting
    def fit(self, x: object, y: object, dt: float, episode_index: object = None) -> Self:
        """Algorithm 1 end to end.

        Args:
            x: ``(N, n)`` leader-limb samples.
            y: ``(N, p)`` assisted-limb samples.
            dt: sample time in s.
            episode_index: ``(N,)`` integer episode ids (episodes contiguous), or None.

        Returns:
            ``self``.
        """
        cfg = self.config
        x_t, y_t, dt, episodes = validate_fit_data(x, y, dt, episode_index, self.dtype_)
        n, p = x_t.shape[1], y_t.shape[1]
        width = self.n_regressors(n)
        if x_t.shape[0] < width:
            raise ValueError(
                f"too few samples for the regressor: got {x_t.shape[0]}, need at "
                f"least D = {width} (the width of Z_i for n = {n} inputs)"
            )
        with tqdm(total=4, desc="GP-IT2PFL fit", disable=not cfg.progress) as bar:
            scaler = ZScore(n, dtype=self.dtype_).fit(x_t)
            z = scaler.transform(x_t)
            kin = self._kinematics(z, dt, episodes, causal=cfg.derivatives == "causal")
            position = self._weighted(kin.position)  # where the antecedents live (w * z)
            centers = self._cluster(position)
            bar.set_postfix_str(f"{centers.shape[0]} rules")
            bar.update()
            # the type-1 ablation has no GP: no observations, no cached factors to store
            m = 0 if cfg.membership == "type1" else min(cfg.gp_observations, x_t.shape[0])
            self._allocate(n, p, centers.shape[0], m, dt)
            self.input_scaler.load_state_dict(scaler.state_dict())
            self.membership.centers.copy_(centers)
            self._fit_output_scaling(y_t)
            self._fit_membership(position, self._weighted(z))
            bar.update()
            regressors = self.regressor(kin)
            targets = (y_t - self.output_mean) / self.output_std
            self._fit_support(kin, targets)
            weights = self.membership.prior(position)
            bar.update()
            self.rls.store_state(self._fit_consequents(regressors, targets, weights, bar))
            self._fit_fallback(position, targets, weights)
            bar.update()
        return self

    def _weighted(self, z: Tensor) -> Tensor:
        """``w * z`` from the config's weights, checked against ``z``'s columns (fit, before
        the ``antecedent_weights`` buffer that :meth:`antecedent` reads exists)."""
        weights = self.config.antecedent_weights
        if weights is None:
            return z
        if len(weights) != z.shape[1]:
            raise ValueError(
                f"antecedent_weights has {len(weights)} entries for {z.shape[1]} inputs: give "
                "one weight per input column, in input order"
            )
        return z * torch.tensor(weights, dtype=z.dtype, device=z.device)

    def _cluster(self, z: Tensor) -> Tensor:
        cfg = self.config
        init = None
        n_rules = cfg.n_rules
        if n_rules is None:
            init = subtractive_clustering(z, radius=cfg.cluster_radius)
            n_rules = init.shape[0]
        if n_rules > z.shape[0]:
            raise ValueError(f"n_rules = {n_rules} exceeds the number of samples {z.shape[0]}")
        result = fuzzy_c_means(
            z,
            n_rules,
            chi=cfg.chi,
            max_iter=cfg.fcm_max_iter,
            tol=cfg.fcm_tol,
            init=init,
            seed=cfg.seed,
        )
        return result.centers

    def _fit_output_scaling(self, y: Tensor) -> None:
        if not self.config.scale_outputs:
            return
        std = y.std(dim=0, correction=1) if y.shape[0] > 1 else torch.ones_like(y[0])
        self.output_mean.copy_(y.mean(dim=0))
        # A constant output column (e.g. a gripper that never moves) keeps unit scale.
        self.output_std.copy_(torch.where(std > 0, std, torch.ones_like(std)))

    def _fit_support(self, kin: Kinematics, targets: Tensor) -> None:
        """Training ranges of the consequent inputs and normalised outputs (models/bounds.py)."""
        cfg = self.config
        margin = 0.0 if cfg.input_margin is None else cfg.input_margin
        for row, values in enumerate(kin):
            lower, upper, width = support_bounds(values, margin)
            self.support_lower[row], self.support_upper[row] = lower, upper
            self.support_margin[row] = width
        margin = 0.0 if cfg.output_margin is None else cfg.output_margin
        lower, upper, width = support_bounds(targets, margin)
        self.output_lower.copy_(lower)
        self.output_upper.copy_(upper)
        self.output_margin.copy_(width)

    def _fit_fallback(self, a: Tensor, targets: Tensor, prior: Tensor) -> None:
        """The fallback's rule means and reference uncertainty (models/fallback.py), from the
        antecedent-space positions ``a (N, n)``."""
        quantile = self.config.fallback_quantile
        if quantile is None:
            return
        rows = training_rows(a.shape[0])
        _, std = self.membership.posterior(a[rows])
        level = uncertainty(prior[rows], std.square() / self.membership.outputscale)
        means, reference = fallback_statistics(prior, targets, level.squeeze(-1), quantile)
        self.get_buffer("fallback_means").copy_(means)
        self.get_buffer("fallback_reference").copy_(reference)

    def _fit_membership(self, z_filtered: Tensor, z_measured: Tensor) -> None:
        cfg = self.config
        if cfg.membership == "type1":
            return
        learn = cfg.kernel_outputscale is None or cfg.kernel_lengthscale is None
        self.membership.fit(
            z_filtered,
            z_measured,
            n_observations=cfg.gp_observations,
            seed=cfg.seed,
            learn_hyperparameters=learn and cfg.gp_iterations > 0,
            learn_noise=cfg.learn_noise,
            n_iter=cfg.gp_iterations,
            optimizer=cfg.gp_optimizer,
            fit_float32=cfg.gp_fit_float32,
        )

    def consequents(self) -> Tensor:
        """The fitted rule consequents H^j stacked, ``(l, p, D)`` (eq 11)."""
        if self.config.rls_mode == "global":
            return split_global(self.rls.H, self.membership.n_rules)
        return self.rls.H

    def _fit_consequents(
        self,
        regressors: Tensor,
        targets: Tensor,
        weights: Tensor,
        bar: tqdm | None = None,
        differentiable: bool = False,
    ) -> RLSState:
        """Runs RLS-DFF over the whole sequence (eq 12-14), in chunks for the progress bar.

        The public :class:`~torch_it2pf.optim.RLSDFFOptimizer` fits the consequents from the
        prior ``H = 0``, ``P = delta I``, with the hyperparameters of ``self.rls`` (stored raw,
        so they can be tuned). Local mode: rule j's RLS sees every sample weighted by its FCM
        grade. Global mode: one RLS on ``[lambda_1 Z, ..., lambda_l Z]`` with unit weights,
        fitting the blended output. ``differentiable`` keeps the autograd graph through the
        unrolled recursion (tuning); it grows with N, so plain fits run without it. With
        ``rls_prior = "evidence"`` each rule's prior scale is chosen by maximum evidence
        (:mod:`torch_it2pf.optim.evidence`, in ``[1e-4 delta, delta]``; not differentiable).
        """
        if self.config.rls_mode == "global":
            regressors = global_regressor(regressors, weights)
            weights = torch.ones_like(weights[:, :1])
        rls = self.rls
        if self.config.rls_prior == "evidence":
            scale = evidence_prior_scale(regressors, targets, weights, float(rls.delta.detach()))
            eye = torch.eye(rls.n_features, dtype=regressors.dtype, device=regressors.device)
            prior = RLSState(torch.zeros_like(rls.H), scale.view(-1, 1, 1) * eye)
            with torch.set_grad_enabled(differentiable):
                return rls.fit(regressors, targets, weights, state=prior)
        with torch.set_grad_enabled(differentiable):
            consequents = torch.zeros(
                rls.n_rules,
                rls.n_outputs,
                rls.n_features,
                dtype=regressors.dtype,
                device=regressors.device,
            )
            optimizer = RLSDFFOptimizer(
                [consequents],
                beta0=rls.beta0,
                beta_star=rls.beta_star,
                delta=rls.delta,
                max_trace_ratio=rls.max_trace_ratio,
                differentiable=differentiable,
                least_squares=rls.least_squares,
            )
            for start in range(0, regressors.shape[0], _RLS_CHUNK):
                stop = start + _RLS_CHUNK
                optimizer.step(regressors[start:stop], targets[start:stop], weights[start:stop])
                if bar is not None:
                    bar.set_postfix_str(f"RLS {min(stop, len(regressors))}/{len(regressors)}")
            return optimizer.rls_state()

    # ------------------------------------------------------------------ inference
    def inference(self) -> FuzzyInference:
        """The scriptable inference module of the current fitted state (rebuilt when a
        parameter or buffer has changed since it was built)."""
        self._require_fitted()
        try:
            key = tuple((id(t), t._version) for t in (*self.parameters(), *self.buffers()))
        except RuntimeError:  # inference-mode tensors keep no version counter
            key = None
        if self._core is None or key is None or key != self._core_key:
            with torch.no_grad():
                object.__setattr__(self, "_core", FuzzyInference(self))
            object.__setattr__(self, "_core_key", key)
        return self._core

    def infer(
        self, kin: Kinematics, consequents: Tensor | None = None, refactorize: bool = False
    ) -> Prediction:
        """Rules, firing intervals and type reduction on precomputed kinematics, in output units.

        Runs :meth:`inference`; with ``consequents`` or ``refactorize`` its buffers are replaced
        by differentiable ones (:func:`~torch_it2pf.models.inference_tensors`), so gradients
        reach the hyperparameters (tuning).

        Args:
            kin: filtered z-scores and their derivatives, each ``(N, n)``.
            consequents: ``(l, p, D)`` H to use instead of the fitted ones (tuning).
            refactorize: recompute the GP factors so gradients reach its hyperparameters.
        """
        core = self.inference()
        if consequents is None and not refactorize:
            return Prediction(*core(*kin))
        tensors = inference_tensors(self, consequents, refactorize)
        return Prediction(*functional_call(core, tensors, tuple(kin), strict=False))

    def features(
        self, x: object, dt: float, episode_index: object = None, causal: bool | None = None
    ) -> Kinematics:
        """Validated z-scores and their per-episode derivatives, each ``(N, n)``."""
        self._require_fitted()
        x_t, dt, episodes = validate_predict_data(x, dt, episode_index, self.n_inputs, self.dtype_)
        causal = self.config.derivatives == "causal" if causal is None else causal
        return self._kinematics(self.input_scaler.transform(x_t), dt, episodes, causal)

    @torch.no_grad()
    def predict(
        self,
        x: object,
        dt: float,
        episode_index: object = None,
        *,
        causal: bool | None = None,
        details: bool = False,
    ) -> Tensor | Prediction:
        """Predicts the assisted limb.

        Args:
            x: ``(N, n)`` leader-limb samples.
            dt: sample time in s.
            episode_index: ``(N,)`` episode ids (derivatives restart at boundaries), or None.
            causal: derivative mode; default the config's ``derivatives``.
            details: return a :class:`Prediction` (interval, firing bounds, rule outputs).

        Returns:
            ``(N, p)`` predictions, or a :class:`Prediction` when ``details``.
        """
        prediction = self.infer(self.features(x, dt, episode_index, causal))
        return prediction if details else prediction.y

    # ------------------------------------------------------------------ streaming
    def init_state(self, batch_size: int) -> StreamState:
        """Streaming state for ``batch_size`` independent streams, before their first sample."""
        self._require_fitted()
        check_batch_size(batch_size)
        n, dtype = self.n_inputs, self.dtype_
        device = self.rls.H.device
        return StreamState(
            torch.zeros(batch_size, n, 3, dtype=dtype, device=device),
            torch.zeros(batch_size, n, 3, 3, dtype=dtype, device=device),
            torch.zeros(batch_size, dtype=torch.bool, device=device),
        )

    @torch.no_grad()
    def step(self, x_t: object, state: StreamState) -> tuple[Tensor, StreamState]:
        """One control-loop step with causal derivatives; equals ``predict(..., causal=True)``.

        Args:
            x_t: ``(B, n)`` current leader-limb samples.
            state: from :meth:`init_state` or the previous step.

        Returns:
            ``(y_t (B, p), new_state)``.
        """
        out, (mean, cov, started) = self.inference().step(
            self._stream_input(x_t, state), tuple(state)
        )
        return out[0], StreamState(mean, cov, started)

    @torch.no_grad()
    def step_details(self, x_t: object, state: StreamState) -> tuple[Prediction, StreamState]:
        """:meth:`step` with the interval, firing bounds and rule outputs of the step."""
        out, (mean, cov, started) = self.inference().step(
            self._stream_input(x_t, state), tuple(state)
        )
        return Prediction(*out), StreamState(mean, cov, started)

    def _stream_input(self, x_t: object, state: StreamState) -> Tensor:
        """``x_t`` as a validated ``(B, n)`` tensor matching ``state``."""
        self._require_fitted()
        x_t = as_float_tensor(x_t, "x_t", self.dtype_).to(self.rls.H.device)
        check_matrix(x_t, "x_t", n_columns=self.n_inputs)
        if not (
            isinstance(state, tuple)
            and len(state) == 3
            and all(isinstance(t, Tensor) for t in state)
        ):
            raise ValueError(
                f"state must be the StreamState of init_state / step (mean, cov, "
                f"started), got {type(state).__name__}"
            )
        state = StreamState(*state)
        if state.mean.dtype != self.dtype_ or state.cov.dtype != self.dtype_:
            raise ValueError(
                f"state has dtype {state.mean.dtype}, the model {self.dtype_}; "
                "use the state init_state returned"
            )
        if state.mean.shape != (x_t.shape[0], self.n_inputs, 3):
            raise ValueError(
                f"state is for a batch of {tuple(state.mean.shape[:2])} but x_t is "
                f"{tuple(x_t.shape)}; call init_state({x_t.shape[0]})"
            )
        return x_t

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: str | Path) -> Path:
        """Writes ``model.safetensors`` and ``config.json`` into directory ``path``."""
        self._require_fitted()
        extra = {
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "dt": self.dt,
            "n_rules": self.n_rules,
            "n_observations": self.membership.train_x.shape[0],
            "metadata": self.metadata,
        }
        return save_checkpoint(
            path, self.kind, self.config.to_dict(), dict(self.state_dict()), extra
        )

    @classmethod
    def load(cls, path: str | Path) -> GPIT2PFL:
        """Restores a model written by :meth:`save`; raises ``CheckpointError`` if it cannot."""

        def build(config: dict, extra: dict) -> GPIT2PFL:
            model = cls(GPIT2PFLConfig.from_dict(config))
            model._allocate(
                int(extra["n_inputs"]),
                int(extra["n_outputs"]),
                int(extra["n_rules"]),
                int(extra["n_observations"]),
                float(extra["dt"]),
            )
            return model

        # beta0 = 1 is a raw +inf (logit of 1)
        return restore_module(
            path, cls.kind, build, infinite_ok=("rls.raw_beta0", "rls.raw_beta_star")
        )
