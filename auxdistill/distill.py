"""The AuxDistill distillation term (paper Eq. 1):

    sum_i w_i(s_t) KL( pi(.|o_t, T_main) || stopgrad pi(.|o_t, T_i) )

averaged over the main-task steps where at least one aux task is relevant. The KL is that of the
full diagonal Gaussian over the action (kl_reduction="sum": summed over the action dimensions,
Eq. 1 as written) or its mean over the dimensions ("mean": the public reference's normalisation,
in which the paper's lambda values were chosen; method.distill_kl_reduction's default).
The caller multiplies it by lambda (method.distill_coef)."""
from __future__ import annotations

import torch

from auxdistill.config.schema import KL_REDUCTIONS


def gaussian_kl(mean_p, log_std_p, mean_q, log_std_q) -> torch.Tensor:
    """KL(N(mean_p, std_p) || N(mean_q, std_q)) for diagonal Gaussians, summed over the last dim."""
    var_p = torch.exp(2 * log_std_p)
    var_q = torch.exp(2 * log_std_q)
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q) ** 2) / (2 * var_q) - 0.5
    return kl.sum(-1)


def relevant_steps(weights: torch.Tensor) -> torch.Tensor:
    """The number of steps where some aux task is relevant (weights [..., N])."""
    return (weights.sum(-1) > 0).sum()


def distill_loss(student_mean, student_log_std, teacher_mean, teacher_log_std, weights,
                 *, kl_reduction: str, num_relevant=None):
    """student_*: [..., A] (main task id); teacher_*: [..., N, A] (one per aux task id), detached
    here; weights: [..., N] in {0, 1}. Returns the weighted KL averaged over relevant steps
    (0 when no step is relevant). num_relevant: the count to average over when these steps are
    one part of a larger batch (default: relevant_steps(weights)). kl_reduction: "sum" or "mean"
    over the A action dimensions."""
    if kl_reduction not in KL_REDUCTIONS:
        raise ValueError(f"kl_reduction={kl_reduction!r} is not one of {KL_REDUCTIONS}")
    t_mean = teacher_mean.detach()
    t_log_std = teacher_log_std.detach()
    kl = gaussian_kl(student_mean.unsqueeze(-2), student_log_std.unsqueeze(-2), t_mean, t_log_std)
    if kl_reduction == "mean":
        kl = kl / student_mean.shape[-1]
    w = weights.to(kl.dtype)
    count = relevant_steps(w) if num_relevant is None else torch.as_tensor(num_relevant)
    return (w * kl).sum() / count.to(kl.dtype).clamp(min=1.0)
