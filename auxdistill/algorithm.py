"""PPO over all tasks plus the AuxDistill distillation term, on one shared recurrent policy.

act() samples actions during rollouts; update() computes GAE returns, updates PopArt, and runs the
PPO epochs over recurrent minibatches. Loss terms are named; `distill` is always computed when the
run has aux tasks, lambda > 0 and main-task envs in the batch (with lambda = 0 its value is
reported as 0 and no teacher pass is run)."""
from __future__ import annotations

from collections import defaultdict
from typing import Dict, List, Optional

import torch
from torch import nn

from auxdistill.config.schema import PPOConfig
from auxdistill.distill import distill_loss, relevant_steps
from auxdistill.distributed import SINGLE_PROCESS, DistributedContext, all_reduce_sum, average_gradients
from auxdistill.model import ActorCritic
from auxdistill.losses import explained_variance, gae, ppo_terms
from auxdistill.relevance import Relevance
from auxdistill.storage import Batch, RolloutStorage


class NonFiniteLossError(RuntimeError):
    """A loss term became NaN or inf."""


class AuxDistillPPO:
    def __init__(self, model: ActorCritic, ppo: PPOConfig, distill_coef: float,
                 relevance: Optional[Relevance], aux_onehot_ids: List[int], seed: int,
                 distill_kl_reduction: str, dist: DistributedContext = SINGLE_PROCESS):
        self.model = model
        self.dist = dist
        self.cfg = ppo
        self.distill_coef = float(distill_coef)
        self.distill_kl_reduction = distill_kl_reduction
        self.relevance = relevance
        self.aux_onehot_ids = list(aux_onehot_ids)
        self.optimizer = torch.optim.Adam(model.parameters(), lr=ppo.lr, eps=1e-5)
        self.generator = torch.Generator().manual_seed(seed)
        self.num_updates_done = 0

    # ---- acting ------------------------------------------------------------------------------
    def set_lr(self, lr: float) -> None:
        for g in self.optimizer.param_groups:
            g["lr"] = lr

    @torch.no_grad()
    def act(self, obs, hidden, starts, onehot_index, deterministic: bool = False):
        feat, hidden = self.model.forward_seq({k: v[None] for k, v in obs.items()}, hidden, starts[None])
        feat = feat[0]
        mean = self.model.action_mean(feat)
        std = self.model.log_std.exp().expand_as(mean)
        if not bool(torch.isfinite(mean).all() & torch.isfinite(std).all()):
            # a diverged policy (e.g. a huge ppo.lr): the NaN stop, not torch's distribution error
            raise NonFiniteLossError(f"the policy's action {'mean' if not bool(torch.isfinite(mean).all()) else 'std'} "
                                     f"is NaN/inf after {self.num_updates_done} update(s): the policy diverged")
        if deterministic:
            action = mean
        else:
            noise = torch.randn(mean.shape, generator=self.generator).to(mean.device)
            action = mean + std * noise
        logp = self.model.distribution(mean).log_prob(action).sum(-1)
        _, value = self.model.value(feat, obs["task_onehot"], onehot_index)
        return action, logp, value, hidden

    @torch.no_grad()
    def value_after(self, obs, hidden, onehot_index, starts=None):
        """Unnormalised value of obs given the hidden state before it (starts: obs begins an
        episode; default none does, as for the final observation of a truncated episode)."""
        if starts is None:
            starts = torch.zeros_like(onehot_index, dtype=torch.bool)
        feat, _ = self.model.forward_seq({k: v[None] for k, v in obs.items()}, hidden, starts[None])
        return self.model.value(feat[0], obs["task_onehot"], onehot_index)[1]

    # ---- learning ----------------------------------------------------------------------------
    def compute_returns(self, storage: RolloutStorage) -> None:
        adv, ret = gae(storage.rewards, storage.values, storage.last_values, storage.terminated,
                       storage.truncated, storage.final_values, storage.gamma, self.cfg.gae_lambda)
        storage.advantages.copy_(adv)
        storage.returns.copy_(ret)

    def _distills(self) -> bool:
        return self.relevance is not None and len(self.aux_onehot_ids) > 0 and self.distill_coef != 0.0

    def _relevant_main_steps(self, storage: RolloutStorage, idx: torch.Tensor):
        """Main-task steps of the env columns idx where some aux task is relevant."""
        cols = idx[storage.is_main[idx]]
        return relevant_steps(self.relevance(storage.plan_receptacle[:, cols], storage.plan_picked[:, cols],
                                             storage.plan_opened[:, cols]))

    def _distill(self, batch: Batch, x: torch.Tensor, mean: torch.Tensor, num_relevant=None) -> torch.Tensor:
        """x, mean: the student's LSTM inputs and action means over the minibatch [T, B, ...];
        num_relevant: see distill_loss."""
        m = batch.is_main
        N = len(self.aux_onehot_ids)
        if not self._distills() or not bool(m.any()):
            return torch.zeros((), device=mean.device)
        w = self.relevance(batch.plan_receptacle[:, m], batch.plan_picked[:, m], batch.plan_opened[:, m])
        # Teacher: the same network under each aux task id, re-unrolled from the stored chunk
        # state in one batched pass. Only (main-task column, aux task) pairs relevant somewhere in
        # the chunk are unrolled (elsewhere the weight is 0), and the LSTM inputs are the
        # student's with the task one-hot swapped, so the visual encoder runs once, not N times.
        col, aux = (w.amax(0) > 0).nonzero(as_tuple=True)
        T, Bm, A = mean.shape[0], int(m.sum()), mean.shape[-1]
        teacher_mean = torch.zeros(T, Bm, N, A, device=mean.device)
        if col.numel():
            with torch.no_grad():
                tx = x.detach()[:, m][:, col].clone()
                onehot = torch.zeros(col.numel(), self.model.num_tasks_max, device=x.device)
                onehot[torch.arange(col.numel()), torch.tensor(self.aux_onehot_ids, device=x.device)[aux]] = 1.0
                tx[..., self.model.task_onehot_slice] = onehot
                hidden = tuple(h[:, m][:, col] for h in batch.hidden)
                tfeat, _ = self.model.unroll(tx, hidden, batch.starts[:, m][:, col])
                teacher_mean[:, col, aux] = self.model.action_mean(tfeat)
        log_std = self.model.log_std
        return distill_loss(mean[:, m], log_std.expand_as(mean[:, m]), teacher_mean,
                            log_std.detach().expand_as(teacher_mean), w,
                            kl_reduction=self.distill_kl_reduction, num_relevant=num_relevant)

    def loss(self, batch: Batch, share: float = 1.0, num_relevant=None):
        """Named loss terms and diagnostics for one minibatch (no optimizer step). When `batch`
        is one part of a minibatch (share: its fraction of the minibatch's envs, num_relevant:
        the minibatch's relevant main-task steps), every term and diagnostic is this part's
        contribution: the parts' terms sum to the whole minibatch's."""
        c = self.cfg
        model = self.model
        x = model.embed_seq(batch.obs)
        feat, _ = model.unroll(x, batch.hidden, batch.starts)
        mean = model.action_mean(feat)
        dist = model.distribution(mean)
        new_logp = dist.log_prob(batch.actions).sum(-1)
        entropy = dist.entropy().sum(-1)
        ids = batch.onehot_index.unsqueeze(0).expand_as(batch.starts)
        vnorm, _ = model.value(feat, batch.obs["task_onehot"], ids)
        head = model.value_head
        targets = head.normalize(batch.returns, ids)
        old_vnorm = head.normalize(batch.values, ids)
        terms, diag = ppo_terms(new_logp, batch.log_probs, batch.advantages, vnorm, old_vnorm,
                                targets, entropy, c.clip, c.clip_value_loss)
        if share != 1.0:  # means over this part -> its share of the minibatch's means
            terms = {k: v * share for k, v in terms.items()}
            diag = {k: v * share for k, v in diag.items()}
        terms["distill"] = self._distill(batch, x, mean, num_relevant)
        terms["total"] = (terms["policy"] + c.value_coef * terms["value"]
                          - c.entropy_coef * terms["entropy"] + self.distill_coef * terms["distill"])
        return terms, diag

    def _stop_if_any_rank(self, problem: Optional[str], device) -> None:
        """Raises NonFiniteLossError on every rank when any rank found `problem` (data parallel:
        one rank stopping alone would leave the others waiting in the next all-reduce)."""
        if self.dist.enabled:
            flag = all_reduce_sum(torch.tensor([0.0 if problem is None else 1.0], device=device), self.dist)
            if problem is None and float(flag[0]) > 0:
                problem = f"another rank hit a NaN/inf loss or value target at update {self.num_updates_done + 1}"
        if problem is not None:
            raise NonFiniteLossError(problem)

    def _accumulate_gradients(self, storage: RolloutStorage, idx: torch.Tensor):
        """Backward of the minibatch idx, in parts of ppo.micro_batch_envs envs (one part if
        unset). Returns the minibatch's terms (detached) and diagnostics."""
        parts = idx.split(self.cfg.micro_batch_envs) if self.cfg.micro_batch_envs else (idx,)
        num_relevant = (self._relevant_main_steps(storage, idx)
                        if len(parts) > 1 and self._distills() else None)
        terms: Dict[str, torch.Tensor] = {}
        diag: Dict[str, float] = defaultdict(float)
        problem = None
        for part in parts:
            share = len(part) / len(idx)
            part_terms, part_diag = self.loss(storage.batch(part), share, num_relevant)
            problem = problem or next((f"loss term {name!r} is {float(val.detach())} at update "
                                       f"{self.num_updates_done + 1}" for name, val in part_terms.items()
                                       if not torch.isfinite(val)), None)
            if problem is None:  # no optimizer step follows a problem, so its backward is skipped
                part_terms["total"].backward()
            for name, val in part_terms.items():
                terms[name] = terms[name] + val.detach() if name in terms else val.detach()
            for name, val in part_diag.items():
                diag[name] += val
        # one collective per minibatch, however many parts: every rank stops or none does
        self._stop_if_any_rank(problem, terms["total"].device)
        return terms, dict(diag)

    def update(self, storage: RolloutStorage) -> Dict[str, float]:
        c = self.cfg
        onehot_index = storage.onehot_index
        self.compute_returns(storage)
        problem = None
        if not bool(torch.isfinite(storage.returns).all()):
            bad = "rewards" if not bool(torch.isfinite(storage.rewards).all()) else "values"
            problem = f"value targets are NaN/inf at update {self.num_updates_done + 1} (non-finite {bad})"
        self._stop_if_any_rank(problem, storage.returns.device)
        ids = onehot_index.unsqueeze(0).expand_as(storage.returns)
        head = self.model.value_head
        head.update(storage.returns, ids,
                    (lambda sums: all_reduce_sum(sums, self.dist)) if self.dist.enabled else None)
        # Scale-free policy gradient across tasks. With normalize_advantage, advantages are
        # standardised within each task id (robust where a task's returns are near constant);
        # otherwise they are expressed in PopArt-normalised units (divided by the task's sigma).
        adv = storage.advantages
        if c.normalize_advantage:
            out = torch.empty_like(adv)
            for oid in onehot_index.unique():
                cols = onehot_index == oid
                a = adv[:, cols]
                out[:, cols] = (a - a.mean()) / (a.std() + 1e-8) if a.numel() > 1 else a - a.mean()
            adv = out
        else:
            adv = adv / head.sigma[ids]
        storage.advantages.copy_(adv)

        sums: Dict[str, float] = defaultdict(float)
        n = 0
        for _ in range(c.epochs):
            for idx in storage.minibatch_indices(c.num_minibatches, self.generator):
                self.optimizer.zero_grad(set_to_none=True)
                terms, diag = self._accumulate_gradients(storage, idx)
                average_gradients(self.model.parameters(), self.dist)  # no-op on one process
                grad_norm = nn.utils.clip_grad_norm_(self.model.parameters(), c.max_grad_norm)
                if not torch.isfinite(grad_norm):
                    raise NonFiniteLossError(
                        f"gradient norm is {float(grad_norm)} at update {self.num_updates_done + 1}")
                self.optimizer.step()
                for name, val in terms.items():
                    sums[name] += float(val.detach())
                for name, val in diag.items():
                    sums[name] += val
                sums["grad_norm"] += float(grad_norm)
                n += 1
        if not bool(torch.stack([torch.isfinite(p).all() for p in self.model.parameters()]).all()):
            # before the runner can checkpoint them: the last checkpoint keeps finite parameters
            raise NonFiniteLossError(f"parameters are NaN/inf after update {self.num_updates_done + 1}")
        self.num_updates_done += 1
        out = {k: v / n for k, v in sums.items()}
        out["explained_variance"] = explained_variance(storage.values.flatten(), storage.returns.flatten())
        return out
