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
"""

import torch
from torch import Tensor

__all__ = ["rls_dff_fit_loop", "rls_dff_step"]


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
def rls_dff_fit_loop(
    h: Tensor,
    p: Tensor,
    zs: Tensor,
    ys: Tensor,
    ws: Tensor,
    beta0: Tensor,
    beta_star: Tensor,
    inv_max_trace: Tensor,
) -> tuple[Tensor, Tensor]:
    """Run :func:`rls_dff_step` over a sequence.

    Args:
        h: initial ``H``, shape ``(l, p, D)``.
        p: initial ``P``, shape ``(l, D, D)``.
        zs: regressors, shape ``(N, D)``.
        ys: targets, shape ``(N, p)``.
        ws: weights, shape ``(N, l)``.
        beta0: eq-14 floor ``beta0``, 0-d.
        beta_star: eq-14 gain ``beta*``, 0-d.
        inv_max_trace: ``1 / max_trace``, 0-d.

    Returns:
        Final ``(H (l, p, D), P (l, D, D))``.
    """
    n_steps, n_rules = ws.shape
    z_cols = zs.view(n_steps, 1, -1, 1).expand(n_steps, n_rules, zs.shape[1], 1)
    z_rows = zs.view(n_steps, 1, 1, -1).expand(n_steps, n_rules, 1, zs.shape[1])
    y_cols = ys.unsqueeze(-1)
    w_cols = ws.view(n_steps, n_rules, 1, 1)
    forget = w_cols * (1.0 - beta0)
    one = torch.ones_like(w_cols[0])
    constant_beta = bool(beta_star == 0.0) and not beta_star.requires_grad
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
