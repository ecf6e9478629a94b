"""Run under torchrun: trains a tiny model on rank-specific data with averaged gradients and
writes what the test compares (parameters, aggregated metrics) to OUT_DIR/rank<k>.pt."""
import os
import sys

import torch

from auxdistill.distributed import (aggregate_metrics, average_gradients, broadcast_module,
                                    init_from_environment, shutdown)


def main(out_dir: str) -> None:
    ctx = init_from_environment("gloo")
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
    torch.save({"params": [p.detach() for p in model.parameters()], "metrics": agg,
                "grad_of_rank_data": data.sum()}, os.path.join(out_dir, f"rank{ctx.rank}.pt"))
    shutdown(ctx)


if __name__ == "__main__":
    main(sys.argv[1])
