"""The AuxDistill distillation term (paper Eq. 1):

    sum_i w_i(s_t) KL( pi(.|o_t, T_main) || stopgrad pi(.|o_t, T_i) )

averaged over the main-task steps where at least one aux task is relevant. The KL is that of the
full diagonal Gaussian over the action (summed over action dimensions), not a per-dimension mean.
The caller multiplies it by lambda (method.distill_coef)."""
from __future__ import annotations

import torch


def gaussian_kl(mean_p, log_std_p, mean_q, log_std_q) -> torch.Tensor:
    """KL(N(mean_p, std_p) || N(mean_q, std_q)) for diagonal Gaussians, summed over the last dim."""
    var_p = torch.exp(2 * log_std_p)
    var_q = torch.exp(2 * log_std_q)
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return kl.sum(-1)


def distill_loss(student_mean, student_log_std, teacher_mean, teacher_log_std, weights):
    """student_*: [..., A] (main task id); teacher_*: [..., N, A] (one per aux task id), detached
    here; weights: [..., N] in {0, 1}. Returns the weighted KL averaged over relevant steps
    (0 when no step is relevant)."""
    t_mean = teacher_mean.detach()
    t_log_std = teacher_log_std.detach()
    kl = gaussian_kl(student_mean.unsqueeze(-2), student_log_std.unsqueeze(-2), t_mean, t_log_std)
    w = weights.to(kl.dtype)
    relevant = (w.sum(-1) > 0).to(kl.dtype)
    return (w * kl).sum() / relevant.sum().clamp(min=1.0)
