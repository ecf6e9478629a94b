"""Pure PPO math: GAE with per-slot discount and truncation bootstrapping, and the PPO loss terms."""
from __future__ import annotations

import torch


def gae(rewards, values, last_values, terminated, truncated, final_values, gamma, lam):
    """Generalised advantage estimation over a rollout [T, B].

    values[t]: V(o_t); last_values [B]: V of the observation after the rollout; final_values[t]:
    V(final_obs_t) where step t truncated (its episode was cut by the horizon: bootstrap from the
    last observation of that episode). Terminated steps do not bootstrap, also where the same
    step hit the horizon (ManiSkill's time limit sets truncated regardless of terminated).
    gamma: scalar or [B]. Returns (advantages, returns), both [T, B]."""
    T = rewards.shape[0]
    gamma = torch.as_tensor(gamma, dtype=rewards.dtype, device=rewards.device).expand_as(rewards[0])
    term = terminated.to(rewards.dtype)
    trunc = (truncated & ~terminated).to(rewards.dtype)  # a terminal step never bootstraps
    done = torch.clamp(term + trunc, max=1.0)
    adv = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in reversed(range(T)):
        nxt = last_values if t == T - 1 else values[t + 1]
        # Value of the state that follows step t within the same episode.
        next_v = trunc[t] * final_values[t] + (1.0 - done[t]) * nxt
        delta = rewards[t] + gamma * next_v - values[t]
        running = delta + gamma * lam * (1.0 - done[t]) * running
        adv[t] = running
    return adv, adv + values


def explained_variance(pred: torch.Tensor, target: torch.Tensor) -> float:
    var = target.var()
    if var.item() < 1e-12:
        return float("nan")
    return float(1.0 - (target - pred).var() / var)


def ppo_terms(new_logp, old_logp, advantages, values, old_values, targets, entropy, clip,
              clip_value_loss: bool):
    """Named PPO loss terms (means over the batch) plus detached diagnostics.

    values / old_values / targets are in the critic's (PopArt-normalised) space."""
    ratio = torch.exp(new_logp - old_logp)
    surr1 = ratio * advantages
    surr2 = torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * advantages
    policy = -torch.min(surr1, surr2).mean()
    v_loss = (values - targets) ** 2
    if clip_value_loss:
        v_clipped = old_values + torch.clamp(values - old_values, -clip, clip)
        v_loss = torch.max(v_loss, (v_clipped - targets) ** 2)
    value = 0.5 * v_loss.mean()
    with torch.no_grad():
        log_ratio = new_logp - old_logp
        diag = {
            "approx_kl": float(((ratio - 1) - log_ratio).mean()),
            "clip_fraction": float(((ratio - 1.0).abs() > clip).float().mean()),
        }
    return {"policy": policy, "value": value, "entropy": entropy.mean()}, diag
