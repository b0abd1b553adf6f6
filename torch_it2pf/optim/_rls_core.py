"""TorchScript core of the membership-weighted RLS with dynamic forgetting (paper eq 12-14).

Per rule j, with sample weight ``w`` (the rule's normalised firing strength), regressor ``z``
``(D,)`` and target ``y`` ``(p,)``:

* innovation ``e = y - H z`` and eq 14, ``beta = beta0 + (1 - beta0)(1 - tanh(beta* e^T e))``;
* forgetting in proportion to the weight, ``beta_w = 1 - w (1 - beta)`` (= eq 14's beta for
  ``w = 1``; no forgetting for a rule that receives no data);
* gain ``k = w P z / (beta_w + w z^T P z)``, ``H <- H + e k^T`` (eq 12);
* ``P <- (P - w P z z^T P / (beta_w + w z^T P z)) / beta_w`` (eq 13), then scaled down so that
  ``trace(P) <= max_trace`` (constant-trace bound against wind-up in directions the regressors do
  not excite).

``P z z^T P`` is formed as the outer product of one vector with itself, which is symmetric bit
for bit, so ``P`` stays exactly symmetric without a symmetrisation pass. Everything is plain
differentiable tensor algebra; scripted functions keep autograd.

With ``beta* = 0`` (the default: eq 14 gives ``beta = 1``, nothing is forgotten) and a trace bound
that cannot bind (``P`` then only shrinks), the recursion is weighted ridge regression written
sample by sample: after the samples, ``P = (P0^-1 + sum_t w_t z_t z_t^T)^-1`` and ``H`` minimises
``sum_t w_t |y_t - H z_t|^2 + (H - H0) P0^-1 (H - H0)^T``. :func:`weighted_least_squares` computes
that estimate directly, by Householder QR of the whitened data stacked under the prior's square
root, a few large batched operations instead of ``N`` small ones; it is as accurate as the
recursion or more (``tests/test_rls.py`` checks both against a 40-digit reference).
"""

import torch
from torch import Tensor

__all__ = ["rls_dff_fit_loop", "rls_dff_step", "weighted_least_squares"]


@torch.jit.script
def rls_dff_step(
    h: Tensor,
    p: Tensor,
    z: Tensor,
    z_row: Tensor,
    y: Tensor,
    w: Tensor,
    w_forget: Tensor,
    one: Tensor,
    beta_star: Tensor,
    inv_max_trace: Tensor,
    constant_beta: bool = False,
) -> tuple[Tensor, Tensor]:
    """One weighted RLS-DFF update of all rules, in batched column-vector layout.

    The layout lets every product be a ``bmm`` (``matmul`` of a batch by a matrix costs several
    times more per call, and per-call cost dominates at these sizes).

    Args:
        h: coefficients ``H``, shape ``(l, p, D)``.
        p: covariances ``P``, shape ``(l, D, D)``.
        z: regressor as a column per rule, shape ``(l, D, 1)`` (an expanded view is fine).
        z_row: the same as a row, shape ``(l, 1, D)``.
        y: target as a column, shape ``(p, 1)``.
        w: sample weight per rule, shape ``(l, 1, 1)``, in ``[0, 1]``.
        w_forget: ``w * (1 - beta0)``, shape ``(l, 1, 1)``.
        one: ones, shape ``(l, 1, 1)`` (passed in to save an allocation per step).
        beta_star: eq-14 gain ``beta*``, 0-d.
        inv_max_trace: ``1 / max_trace``, 0-d.
        constant_beta: ``beta* = 0`` (no gradient to it): eq 14 gives ``beta = 1`` exactly,
            so the innovation's norm and ``tanh`` are skipped (the same numbers).

    Returns:
        Updated ``(H (l, p, D), P (l, D, D))``.
    """
    pz = torch.bmm(p, z)  # (l, D, 1)
    pz_row = pz.transpose(1, 2)
    e = y - torch.bmm(h, z)  # (l, p, 1)
    if constant_beta:
        beta = one
    else:
        tanh = torch.tanh(beta_star * torch.bmm(e.transpose(1, 2), e))
        beta = torch.addcmul(one, w_forget, tanh, value=-1.0)  # (l, 1, 1)
    g = w / torch.addcmul(beta, w, torch.bmm(z_row, pz))
    h = torch.baddbmm(h, e, g * pz_row)
    p = torch.addcmul(p, g, pz * pz_row, value=-1.0)
    trace = p.diagonal(0, 1, 2).sum(1, keepdim=True).unsqueeze(2)
    return h, p / torch.maximum(beta, trace * inv_max_trace)


@torch.jit.script
def weighted_least_squares(
    h: Tensor, p: Tensor, zs: Tensor, ys: Tensor, ws: Tensor, block: int = 4096
) -> tuple[Tensor, Tensor]:
    """The estimate of eq 12-13 with ``beta = 1`` after the samples, in closed form (module doc).

    Rule j's data rows ``sqrt(w) [z^T, y^T]`` are stacked under its prior rows ``R0 [I, H0^T]``
    (``R0 = L^-1`` for ``P0 = L L^T``, so ``R0^T R0 = P0^-1``) and reduced to a triangular factor
    by QR, ``block`` data rows at a time (which bounds the memory); the factor's first D rows
    ``[R, c]`` give ``H^T = R^-1 c`` and ``P = R^-1 R^-T`` (symmetrised, so exactly symmetric).
    A rule with no weight in the samples keeps its ``H`` and ``P`` exactly. No autograd (the
    QR's ``R``-only mode): :func:`rls_dff_fit_loop` takes the recursion when a gradient is asked
    for.

    Args:
        h: ``H0 (l, p, D)``; p: ``P0 (l, D, D)``, symmetric positive definite.
        zs: ``(N, D)``; ys: ``(N, p)``; ws: ``(N, l)`` in ``[0, 1]``.
        block: data rows per QR.

    Returns:
        ``(H (l, p, D), P (l, D, D))``.
    """
    n_rules, width = p.shape[0], p.shape[-1]
    eye = torch.eye(width, dtype=p.dtype, device=p.device).expand(n_rules, width, width)
    root = torch.linalg.solve_triangular(torch.linalg.cholesky(p), eye, upper=False)
    factor = torch.cat([root, torch.bmm(root, h.transpose(1, 2))], -1)  # (l, D, D + p)
    rows = torch.cat([zs, ys], -1)
    for start in range(0, zs.shape[0], block):
        weight = ws[start : start + block].transpose(0, 1).sqrt().unsqueeze(-1)  # (l, C, 1)
        stacked = torch.cat([factor, rows[start : start + block].unsqueeze(0) * weight], 1)
        factor = torch.linalg.qr(stacked, mode="r")[1][:, :width]
    upper = factor[:, :, :width]
    h_new = torch.linalg.solve_triangular(upper, factor[:, :, width:], upper=True).transpose(1, 2)
    inverse = torch.linalg.solve_triangular(upper, eye, upper=True)
    p_new = torch.bmm(inverse, inverse.transpose(1, 2))
    p_new = 0.5 * (p_new + p_new.transpose(1, 2))
    active = (ws > 0).any(0).view(n_rules, 1, 1)
    return torch.where(active, h_new, h), torch.where(active, p_new, p)


@torch.jit.script
def rls_dff_fit_loop(
    h: Tensor,
    p: Tensor,
    zs: Tensor,
    ys: Tensor,
    ws: Tensor,
    beta0: Tensor,
    beta_star: Tensor,
    inv_max_trace: Tensor,
    least_squares: bool = True,
) -> tuple[Tensor, Tensor]:
    """Run :func:`rls_dff_step` over a sequence; with ``least_squares``,
    :func:`weighted_least_squares` where it gives the recursion's estimate (``beta* = 0``,
    ``trace(P0) <= max_trace``) and no gradient is asked for (no input requires one).

    Args:
        h: initial ``H``, shape ``(l, p, D)``.
        p: initial ``P``, shape ``(l, D, D)``.
        zs: regressors, shape ``(N, D)``.
        ys: targets, shape ``(N, p)``.
        ws: weights, shape ``(N, l)``.
        beta0: eq-14 floor ``beta0``, 0-d.
        beta_star: eq-14 gain ``beta*``, 0-d.
        inv_max_trace: ``1 / max_trace``, 0-d.
        least_squares: allow the closed form (else always the recursion, sample by sample).

    Returns:
        Final ``(H (l, p, D), P (l, D, D))``.
    """
    constant_beta = bool(beta_star == 0.0) and not beta_star.requires_grad
    graph = h.requires_grad or p.requires_grad or zs.requires_grad or ys.requires_grad
    graph = torch.is_grad_enabled() and (graph or ws.requires_grad or inv_max_trace.requires_grad)
    if least_squares and constant_beta and not graph:
        if bool((p.diagonal(0, 1, 2).sum(1) * inv_max_trace <= 1.0).all()):
            return weighted_least_squares(h, p, zs, ys, ws)
    n_steps, n_rules = ws.shape
    z_cols = zs.view(n_steps, 1, -1, 1).expand(n_steps, n_rules, zs.shape[1], 1)
    z_rows = zs.view(n_steps, 1, 1, -1).expand(n_steps, n_rules, 1, zs.shape[1])
    y_cols = ys.unsqueeze(-1)
    w_cols = ws.view(n_steps, n_rules, 1, 1)
    forget = w_cols * (1.0 - beta0)
    one = torch.ones_like(w_cols[0])
    for i in range(n_steps):
        h, p = rls_dff_step(
            h,
            p,
            z_cols[i],
            z_rows[i],
            y_cols[i],
            w_cols[i],
            forget[i],
            one,
            beta_star,
            inv_max_trace,
            constant_beta,
        )
    return h, p
