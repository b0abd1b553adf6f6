"""A footprint of uncertainty that moves the prediction: the fallback off the training data.

The GP membership of rule ``j`` (eq 15-19) has the FCM grade as its prior mean and kernel
variance ``sigma_j^2``; its posterior variance ``var_j(z)`` falls below ``sigma_j^2`` near the
rule's observations and returns to it away from them. The *uncertainty* of a query is the
firing-weighted variance ratio

    u(z) = sum_j mu_j(z) var_j(z) / sigma_j^2          (mu_j the FCM grades, eq 6; 0 <= u <= 1)

and its *excess* over the training data is ``e(z) = clamp((u - u_q) / (1 - u_q), 0, 1)``, with
``u_q`` the level of ``u`` that a quantile ``q`` of the training frames stays below. Where
``e > 0`` the type-reduced interval moves towards the *conservative local estimate*
``c(z) = sum_j mu_j(z) c_j``, the rules' FCM-weighted training means ``c_j`` (a zero-order TSK
model: a convex combination of training outputs, so it cannot extrapolate):

    [y_l, y_r] <- (1 - e) [y_l, y_r] + e c(z),          y = (y_l + y_r) / 2  (eq 23).

On the training data (``e = 0`` on a fraction ``q`` of its frames) the prediction is the
polynomial model's; far from it (``u -> 1``) it is ``c(z)``, whatever the consequents' polynomials
would extrapolate to. ``GPIT2PFLConfig.fallback_quantile`` switches it on.
"""

import torch
from torch import Tensor

__all__ = [
    "FALLBACK_SAMPLES",
    "blend_towards_estimate",
    "fallback_statistics",
    "training_rows",
    "uncertainty",
]

#: Training frames (evenly strided) on which the reference level ``u_q`` is measured.
FALLBACK_SAMPLES = 4096


def uncertainty(prior: Tensor, variance_ratio: Tensor) -> Tensor:
    """``u (N, 1)`` from FCM grades ``prior (N, l)`` and ``var_j / sigma_j^2 (N, l)``."""
    return (prior * variance_ratio).sum(-1, keepdim=True)


def training_rows(n_frames: int) -> Tensor:
    """At most :data:`FALLBACK_SAMPLES` evenly strided row indices of ``n_frames`` frames."""
    count = min(n_frames, FALLBACK_SAMPLES)
    return torch.linspace(0, n_frames - 1, count).round().long()


def fallback_statistics(
    prior: Tensor, targets: Tensor, sampled_uncertainty: Tensor, quantile: float
) -> tuple[Tensor, Tensor]:
    """The rules' training means and the reference uncertainty.

    Args:
        prior: ``(N, l)`` FCM grades of the training frames (the RLS weights).
        targets: ``(N, p)`` normalised training outputs.
        sampled_uncertainty: ``(M,)`` ``u`` at the frames :func:`training_rows` picks.
        quantile: ``q`` in ``(0, 1)``.

    Returns:
        ``(means (l, p), reference ())``: ``c_j`` and ``u_q`` of the module docstring.
    """
    weight = prior.sum(0).clamp_min(torch.finfo(prior.dtype).tiny).unsqueeze(-1)
    means = prior.transpose(0, 1) @ targets / weight
    return means, torch.quantile(sampled_uncertainty, quantile)


def blend_towards_estimate(
    interval: Tensor,
    prior: Tensor,
    variance_ratio: Tensor,
    means: Tensor,
    reference: Tensor,
) -> Tensor:
    """``interval (N, 2, p)`` moved towards ``c(z)`` by the excess uncertainty (normalised units).

    Args:
        interval: ``(N, 2, p)`` type-reduced ``[y_l, y_r]``.
        prior: ``(N, l)`` FCM grades.
        variance_ratio: ``(N, l)`` ``var_j / sigma_j^2``.
        means: ``(l, p)`` rule training means ``c_j``.
        reference: ``()`` training level ``u_q``.
    """
    excess = ((uncertainty(prior, variance_ratio) - reference) / (1.0 - reference)).clamp(0.0, 1.0)
    estimate = prior @ means  # (N, p)
    return torch.lerp(interval, estimate.unsqueeze(1), excess.unsqueeze(-1))
