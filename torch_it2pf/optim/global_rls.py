"""The global alternative to the local RLS: one regression on the fuzzily weighted regressor.

The paper does not say which samples train which rule. :class:`~torch_it2pf.optim.RLSDFF` with
``n_rules = l`` is the local reading (each rule its own weighted RLS); the global reading fits the
blended output ``y = sum_j lambda_j H^j Z`` directly, as one RLS on the concatenated regressor
``[lambda_1 Z, ..., lambda_l Z]`` (dimension ``l D``) with coefficients ``[H^1, ..., H^l]``:
``RLSDFF(1, l * D, p)`` fitted on :func:`global_regressor` with unit weights, then
:func:`split_global` gives the per-rule ``H^j``. It fits the blended output better and costs
``O((l D)^2)`` per step instead of ``O(l D^2)``; the local rules are each a valid local model.
``benchmarks/estimation.py`` compares the two.
"""

from torch import Tensor

__all__ = ["global_regressor", "split_global"]


def global_regressor(Z: Tensor, weights: Tensor) -> Tensor:
    """``[lambda_1 Z, ..., lambda_l Z]``.

    Args:
        Z: regressors, shape ``(*batch, D)``.
        weights: normalised firing strengths ``lambda_j``, shape ``(*batch, l)``.

    Returns:
        Shape ``(*batch, l * D)``, rule-major (entries ``j * D .. (j + 1) * D - 1`` are rule j's).
    """
    if Z.shape[:-1] != weights.shape[:-1]:
        raise ValueError(
            f"Z (*batch, D) and weights (*batch, l) need the same batch shape, got "
            f"{tuple(Z.shape)} and {tuple(weights.shape)}"
        )
    return (weights.unsqueeze(-1) * Z.unsqueeze(-2)).flatten(-2)


def split_global(H: Tensor, n_rules: int) -> Tensor:
    """Per-rule coefficients from a global fit.

    Args:
        H: global coefficients, shape ``(1, p, l * D)`` (the ``H`` of ``RLSDFF(1, l * D, p)``)
            or ``(p, l * D)``.
        n_rules: number of rules ``l``.

    Returns:
        ``H^j`` stacked, shape ``(l, p, D)``.
    """
    h = H[0] if H.dim() == 3 else H
    if h.dim() != 2 or h.shape[1] % n_rules != 0 or (H.dim() == 3 and H.shape[0] != 1):
        raise ValueError(
            f"H must have shape (1, p, l * D) or (p, l * D) with l = {n_rules}, "
            f"got {tuple(H.shape)}"
        )
    return h.reshape(h.shape[0], n_rules, -1).transpose(0, 1)
