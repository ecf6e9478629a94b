"""Run under torchrun: trains a tiny model on rank-specific data with averaged gradients and
writes what the test compares (parameters, aggregated metrics) to OUT_DIR/rank<k>.pt."""
import os
import sys

import torch

from auxdistill.distributed import (aggregate_metrics, average_gradients, broadcast_module,
                                    init_from_environment, same_on_every_rank, shutdown)


def main(out_dir: str) -> None:
    # The device-map form that GPU runs use ("cpu:gloo,cuda:nccl"), with its CPU half only.
    ctx = init_from_environment("cpu:gloo")
    torch.manual_seed(100 + ctx.rank)  # deliberately different initialisations per rank
    model = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))
    broadcast_module(model, ctx)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    data = torch.randn(16, 4, generator=torch.Generator().manual_seed(ctx.rank))
    for _ in range(5):
        opt.zero_grad()
        loss = model(data).pow(2).mean()
        loss.backward()
        average_gradients(model.parameters(), ctx)
        opt.step()
    # rank r saw r + 1 episodes with success rate r / (r + 1) ... plus an empty metric on rank 0
    metrics = {"success": ctx.rank / (ctx.rank + 1), "rare": float("nan") if ctx.rank == 0 else 1.0}
    counts = {"success": ctx.rank + 1, "rare": 0 if ctx.rank == 0 else 2}
    agg = aggregate_metrics(metrics, counts, ctx)
    agree = [same_on_every_rank("run/dir", ctx), same_on_every_rank(f"run/dir{ctx.rank}", ctx)]
    try:  # as many keys on each rank, but not the same ones: every rank refuses, none hangs
        aggregate_metrics({f"k{ctx.rank}": 1.0}, None, ctx)
        refused = None
    except RuntimeError as exc:
        refused = str(exc)
    torch.save({"params": [p.detach() for p in model.parameters()], "metrics": agg,
                "grad_of_rank_data": data.sum(),
                "agree": agree, "refused": refused}, os.path.join(out_dir, f"rank{ctx.rank}.pt"))
    shutdown(ctx)


if __name__ == "__main__":
    main(sys.argv[1])
