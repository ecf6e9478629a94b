"""Rollout storage with a recurrent minibatch generator over whole-env sequence chunks.

One chunk is one env's full rollout (ppo.rollout_steps steps) with the LSTM state stored at its
start; minibatches split the envs, so every sequence is re-unrolled from its stored state.

With depth_storage="int16_mm" (ppo.depth_storage's default) depth is kept as int16 millimetres:
half the bytes of float32 (3 GiB instead of 6 GiB at scale=paper) and lossless, because
ManiSkill's cameras (minimal shader) render depth as int16 millimetres, which the contract turns
into float metres. Depth that is not whole millimetres would be rounded, so the storage refuses it
(checked on the first step of each rollout) and names depth_storage="float32" as the fix."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterator, Optional

import torch

from auxdistill.config.schema import DEPTH_STORAGE
from tasks.api import depth_m_to_mm, depth_mm_to_m


class DepthStorageError(ValueError):
    """The rollout's depth cannot be kept as int16 millimetres without changing it."""


@dataclass
class Batch:
    obs: Dict[str, torch.Tensor]  # [T, b, ...]
    starts: torch.Tensor  # [T, b]
    hidden: tuple  # ([L, b, H], [L, b, H])
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor  # unnormalised, from the rollout
    advantages: torch.Tensor
    returns: torch.Tensor
    onehot_index: torch.Tensor  # [b]
    is_main: torch.Tensor  # [b] bool
    plan_receptacle: torch.Tensor
    plan_picked: torch.Tensor
    plan_opened: torch.Tensor


@dataclass(frozen=True)
class Columns:
    """What each env column of the rollout is, [B] each: the one-hot id its task shows, whether
    it runs the main task, and its discount."""

    onehot_index: torch.Tensor
    is_main: torch.Tensor
    gamma: torch.Tensor


class RolloutStorage:
    def __init__(self, T: int, B: int, obs_shapes: dict, obs_dtypes: dict, action_dim: int,
                 num_layers: int, hidden: int, device, depth_storage: str,
                 columns: Optional[Columns] = None):
        """columns: the env columns' layout, which the update reads (None: a storage that is only
        filled or sized, never learned from)."""
        if depth_storage not in DEPTH_STORAGE:
            raise ValueError(f"depth_storage={depth_storage!r} is not one of {DEPTH_STORAGE}")
        self.T, self.B = T, B
        self.columns = columns
        self.depth_in_mm = depth_storage == "int16_mm" and "depth" in obs_shapes
        z = lambda *s, dtype=torch.float32: torch.zeros(*s, dtype=dtype, device=device)  # noqa: E731
        stored_dtype = dict(obs_dtypes, **({"depth": torch.int16} if self.depth_in_mm else {}))
        self.obs = {k: z(T, B, *shape, dtype=stored_dtype[k]) for k, shape in obs_shapes.items()}
        self.starts = z(T, B, dtype=torch.bool)
        self.actions = z(T, B, action_dim)
        self.log_probs = z(T, B)
        self.values = z(T, B)
        self.rewards = z(T, B)
        self.terminated = z(T, B, dtype=torch.bool)
        self.truncated = z(T, B, dtype=torch.bool)
        self.final_values = z(T, B)
        self.plan_receptacle = z(T, B, dtype=torch.long)
        self.plan_picked = z(T, B, dtype=torch.bool)
        self.plan_opened = z(T, B, dtype=torch.bool)
        self.h0 = z(num_layers, B, hidden)
        self.c0 = z(num_layers, B, hidden)
        self.last_values = z(B)
        self.advantages = z(T, B)
        self.returns = z(T, B)

    @property
    def onehot_index(self) -> torch.Tensor:
        return self._columns().onehot_index

    @property
    def is_main(self) -> torch.Tensor:
        return self._columns().is_main

    @property
    def gamma(self) -> torch.Tensor:
        return self._columns().gamma

    def _columns(self) -> Columns:
        if self.columns is None:
            raise ValueError("this rollout storage was built without its columns' layout")
        return self.columns

    def nbytes(self) -> int:
        """Bytes of all the buffers (exact also for a storage on the "meta" device, which allocates
        nothing: how scripts/activation_memory.py sizes a config's rollout)."""
        tensors = [v for v in vars(self).values() if isinstance(v, torch.Tensor)] + list(self.obs.values())
        return sum(t.numel() * t.element_size() for t in tensors)

    def set_initial_hidden(self, hidden) -> None:
        self.h0.copy_(hidden[0])
        self.c0.copy_(hidden[1])

    def insert(self, t: int, obs: dict, starts, plan: dict, actions, log_probs, values) -> None:
        for k in self.obs:
            if k == "depth" and self.depth_in_mm:
                self._insert_depth_mm(t, obs[k])
            else:
                self.obs[k][t].copy_(obs[k])
        self.starts[t].copy_(starts)
        self.plan_receptacle[t].copy_(plan["plan_receptacle"])
        self.plan_picked[t].copy_(plan["plan_picked"])
        self.plan_opened[t].copy_(plan["plan_opened"])
        self.actions[t].copy_(actions)
        self.log_probs[t].copy_(log_probs)
        self.values[t].copy_(values)

    def _insert_depth_mm(self, t: int, depth: torch.Tensor) -> None:
        self.obs["depth"][t].copy_(depth_m_to_mm(depth))
        # one host read per rollout: the update must see exactly what the policy acted on
        if t == 0 and not torch.equal(depth_mm_to_m(self.obs["depth"][t]), depth.float()):
            err = (depth_mm_to_m(self.obs["depth"][t]) - depth).abs().max()
            raise DepthStorageError(
                f"depth is not whole millimetres in the int16 range (int16 storage would change it "
                f"by up to {float(err):.2g} m); set ppo.depth_storage=float32 for this env")

    def stored_obs(self, key: str, cols) -> torch.Tensor:
        """Observation `key` [T, len(cols), ...] of the env columns cols, in the contract's dtype."""
        v = self.obs[key][:, cols]
        return depth_mm_to_m(v) if key == "depth" and self.depth_in_mm else v

    def insert_outcome(self, t: int, rewards, terminated, truncated, final_values) -> None:
        self.rewards[t].copy_(rewards)
        self.terminated[t].copy_(terminated)
        self.truncated[t].copy_(truncated)
        self.final_values[t].copy_(final_values)

    def minibatch_indices(self, num_minibatches: int, generator: torch.Generator) -> Iterator[torch.Tensor]:
        """A random split of the env columns into num_minibatches index sets, stratified by task:
        each set holds the same share of every task's envs (to within one env), so every gradient
        step averages over all tasks, as the paper's loss does. (An unstratified split of 6 tasks
        x 2 envs into 2 halves puts both main-task envs in one half 45% of the time.)"""
        perm = torch.randperm(self.B, generator=generator)
        grouped = perm[torch.argsort(self.onehot_index.cpu()[perm], stable=True)]  # each task's envs shuffled
        dealt = [grouped[j::num_minibatches] for j in range(num_minibatches)]  # equal sizes
        for j in torch.randperm(num_minibatches, generator=generator).tolist():  # no set always first
            yield dealt[j].to(self.starts.device)

    def batch(self, idx: torch.Tensor) -> Batch:
        """The env columns idx (gathered: a copy)."""
        return Batch(
            obs={k: self.stored_obs(k, idx) for k in self.obs},
            starts=self.starts[:, idx],
            hidden=(self.h0[:, idx], self.c0[:, idx]),
            actions=self.actions[:, idx],
            log_probs=self.log_probs[:, idx],
            values=self.values[:, idx],
            advantages=self.advantages[:, idx],
            returns=self.returns[:, idx],
            onehot_index=self.onehot_index[idx],
            is_main=self.is_main[idx],
            plan_receptacle=self.plan_receptacle[:, idx],
            plan_picked=self.plan_picked[:, idx],
            plan_opened=self.plan_opened[:, idx],
        )
