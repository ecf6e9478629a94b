"""PopArt (Hessel et al. 2019), one set of return statistics per task id.

The critic's last layer outputs normalised values, one per task id; `denormalize` maps them to
returns with the per-task (mu, sigma). After each statistics update the layer is rescaled so that
its unnormalised outputs are preserved exactly (up to float rounding).

Statistics are exponential moving averages of the per-task batch mean and mean square of the
value targets with step beta, bias-corrected like Adam's moments: the k-th update of a task uses
step beta / (1 - (1 - beta)^k), so the first update takes the batch statistics and later ones
converge to the plain EMA with step beta. Without the correction the initial (0, 1) would dominate
for ~1/beta updates, longer than any CPU run.
"""
from __future__ import annotations

import torch
from torch import nn

SIGMA_MIN = 1e-4
SIGMA_MAX = 1e6


def popart_sigma(mu: torch.Tensor, nu: torch.Tensor) -> torch.Tensor:
    return (nu - mu * mu).clamp(min=SIGMA_MIN ** 2).sqrt().clamp(max=SIGMA_MAX)


def popart_update(mu, nu, count, weight, bias, targets, task_ids, beta, reduce_sums=None):
    """Pure PopArt statistics update with output preservation.

    mu, nu, count: [K] running mean, second moment, number of updates per task; weight [K, D],
    bias [K]: the normalised value layer; targets [M] value targets of task ids task_ids [M].
    reduce_sums: optional map of the stacked per-task [count, sum, sum of squares] (shape [3, K])
    to their totals over data-parallel ranks, so every rank applies the same statistics.
    Returns new (mu, nu, count, weight, bias)."""
    K = mu.shape[0]
    t = targets.detach().to(mu.dtype).reshape(-1)
    ids = task_ids.reshape(-1).long()
    n = torch.zeros(K, dtype=mu.dtype, device=mu.device).index_add_(0, ids, torch.ones_like(t))
    s1 = torch.zeros_like(n).index_add_(0, ids, t)
    s2 = torch.zeros_like(n).index_add_(0, ids, t * t)
    if reduce_sums is not None:
        n, s1, s2 = reduce_sums(torch.stack([n, s1, s2])).unbind(0)
    present = n > 0
    m1 = torch.where(present, s1 / n.clamp(min=1), mu)
    m2 = torch.where(present, s2 / n.clamp(min=1), nu)
    new_count = count + present.to(count.dtype)
    step = beta / (1.0 - (1.0 - beta) ** new_count.double().clamp(min=1))  # float64: beta is tiny
    step = torch.where(present, step, torch.zeros_like(step)).to(mu.dtype)
    new_mu = (1 - step) * mu + step * m1
    new_nu = (1 - step) * nu + step * m2
    sigma, new_sigma = popart_sigma(mu, nu), popart_sigma(new_mu, new_nu)
    w64, b64 = weight.detach().double(), bias.detach().double()
    ratio = (sigma / new_sigma).double()
    new_w = (w64 * ratio[:, None]).to(weight.dtype)
    new_b = ((sigma.double() * b64 + mu.double() - new_mu.double()) / new_sigma.double()).to(bias.dtype)
    return new_mu, new_nu, new_count, new_w, new_b


class PopArtHead(nn.Module):
    """Linear layer to K normalised values plus per-task statistics (buffers, so checkpointed)."""

    def __init__(self, in_features: int, num_tasks: int, beta: float):
        super().__init__()
        self.linear = nn.Linear(in_features, num_tasks)
        self.beta = beta
        self.register_buffer("mu", torch.zeros(num_tasks))
        self.register_buffer("nu", torch.ones(num_tasks))
        self.register_buffer("count", torch.zeros(num_tasks))

    @property
    def sigma(self) -> torch.Tensor:
        return popart_sigma(self.mu, self.nu)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised values [..., K]."""
        return self.linear(x)

    def normalize(self, values: torch.Tensor, task_ids: torch.Tensor) -> torch.Tensor:
        return (values - self.mu[task_ids]) / self.sigma[task_ids]

    def denormalize(self, values: torch.Tensor, task_ids: torch.Tensor) -> torch.Tensor:
        return values * self.sigma[task_ids] + self.mu[task_ids]

    @torch.no_grad()
    def update(self, targets: torch.Tensor, task_ids: torch.Tensor, reduce_sums=None) -> None:
        mu, nu, count, w, b = popart_update(self.mu, self.nu, self.count, self.linear.weight,
                                            self.linear.bias, targets, task_ids, self.beta,
                                            reduce_sums)
        self.mu.copy_(mu)
        self.nu.copy_(nu)
        self.count.copy_(count)
        self.linear.weight.copy_(w)
        self.linear.bias.copy_(b)
