"""Data-parallel training in the style of DD-PPO over torch.distributed.

Launched with torchrun (one process per GPU, or several CPU processes with gloo): every rank steps
its own env batch, computes gradients on its own rollouts, and the gradients are averaged across
ranks before each optimizer step, so parameters stay identical on every rank. Anything that
updates state outside the optimizer (PopArt statistics, metrics) must use the same all-reduced
quantities on every rank.
"""
from __future__ import annotations

import os
import zlib
from dataclasses import dataclass
from datetime import timedelta
from typing import Iterable

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistributedContext:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


SINGLE_PROCESS = DistributedContext()
COLLECTIVE_TIMEOUT = timedelta(hours=2)


def default_backend(cuda: bool) -> str:
    """The process-group backend: NCCL for CUDA tensors (gradients, PopArt sums) where there is a
    GPU, and gloo for CPU tensors (metric sums, agreement checks) always, since NCCL alone serves
    CUDA tensors only and every CPU collective would fail."""
    return "cpu:gloo,cuda:nccl" if cuda else "gloo"


def init_from_environment(backend: str | None = None) -> DistributedContext:
    """Joins the process group described by torchrun's environment variables, if any.

    Without WORLD_SIZE (a plain `python` launch) this returns the single-process context and does
    not touch torch.distributed."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        return SINGLE_PROCESS
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", rank))
    if backend is None:
        backend = default_backend(torch.cuda.is_available())
    if "nccl" in backend:
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        # Only rank 0 runs the periodic evaluation; the others wait for it in the next all-reduce,
        # so the collective timeout must outlast an evaluation (NCCL's default is 10 minutes).
        dist.init_process_group(backend=backend, rank=rank, world_size=world_size, timeout=COLLECTIVE_TIMEOUT)
    return DistributedContext(rank=rank, world_size=world_size, local_rank=local_rank)


def rank_device(device: str, ctx: DistributedContext) -> str:
    """The torch device of this rank's learner and simulator: a bare "cuda" becomes the rank's
    own GPU (cuda:<local rank>), so one node's ranks do not all land on GPU 0."""
    if ctx.enabled and device == "cuda":
        return f"cuda:{ctx.local_rank}"
    return device


def shutdown(ctx: DistributedContext) -> None:
    if ctx.enabled and dist.is_initialized():
        dist.destroy_process_group()


def broadcast_module(module: torch.nn.Module, ctx: DistributedContext) -> None:
    """Copies rank 0's parameters and buffers to every rank (call once after construction)."""
    if not ctx.enabled:
        return
    for tensor in [*module.parameters(), *module.buffers()]:
        dist.broadcast(tensor.data, src=0)


def average_gradients(params: Iterable[torch.nn.Parameter], ctx: DistributedContext) -> None:
    """Replaces each gradient by its mean over ranks, in one flat all-reduce.

    A parameter without a gradient on this rank contributes zeros, so every rank ends with the same
    gradient for every parameter."""
    if not ctx.enabled:
        return
    params = [p for p in params if p.requires_grad]
    for p in params:
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    flat = torch.cat([p.grad.reshape(-1) for p in params])
    dist.all_reduce(flat, op=dist.ReduceOp.SUM)
    flat /= ctx.world_size
    offset = 0
    for p in params:
        n = p.grad.numel()
        p.grad.copy_(flat[offset:offset + n].view_as(p.grad))
        offset += n


def all_reduce_sum(tensor: torch.Tensor, ctx: DistributedContext) -> torch.Tensor:
    """Sum of `tensor` over ranks (a new tensor; the input is untouched)."""
    out = tensor.clone()
    if ctx.enabled:
        dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out


def aggregate_metrics(metrics: dict[str, float], counts: dict[str, float] | None,
                      ctx: DistributedContext) -> dict[str, float]:
    """Count-weighted mean of each metric over ranks; identical on every rank.

    `counts[key]` is how many samples the rank's value of `key` averages (e.g. finished episodes);
    a missing count weighs the rank by 1. A metric whose total count is 0 is dropped."""
    if not ctx.enabled:
        return dict(metrics)
    keys = sorted(metrics)
    if not same_on_every_rank("\n".join(keys), ctx):
        raise RuntimeError("ranks report different metric keys; cannot aggregate")
    weights = torch.tensor([float((counts or {}).get(k, 1.0)) for k in keys], dtype=torch.float64)
    values = torch.tensor([float(metrics[k]) for k in keys], dtype=torch.float64)
    values = torch.where(weights > 0, values, torch.zeros_like(values))  # NaN means of nothing
    totals = all_reduce_sum(torch.stack([values * weights, weights]), ctx)
    return {k: (totals[0, i] / totals[1, i]).item() for i, k in enumerate(keys) if totals[1, i] > 0}


def same_on_every_rank(text: str, ctx: DistributedContext) -> bool:
    """Whether every rank passed the same `text` (compared by CRC-32 and length). Every rank gets
    the same answer, so all of them can raise together instead of some hanging in the next
    collective."""
    if not ctx.enabled:
        return True
    mine = torch.tensor([float(zlib.crc32(text.encode())), float(len(text))], dtype=torch.float64)
    both = torch.cat([mine, -mine])
    dist.all_reduce(both, op=dist.ReduceOp.MAX)  # [max, -min]: equal everywhere iff max == min
    return bool(torch.equal(both[:2], -both[2:]))
