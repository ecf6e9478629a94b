"""Run under torchrun: the real Runner on the toy env, data parallel over gloo. Rank k trains in
OUT_DIR/rank<k> (so the test can check that only rank 0 writes files) and saves its final
parameters and local episode returns to OUT_DIR/params<k>.pt."""
import sys
from pathlib import Path

import torch

from auxdistill.distributed import init_from_environment, shutdown
from auxdistill.train import build_runner
from toy_run import toy_run_config


def main(out_dir: str) -> None:
    ctx = init_from_environment("gloo")
    typed = toy_run_config()
    run_dir = Path(out_dir) / f"rank{ctx.rank}"
    runner = build_runner(typed, run_dir, {}, with_eval=False, resume="never", dist=ctx)
    runner.run()
    returns = {n: list(w["return"]) for n, w in runner.windows.items()}
    torch.save({"params": [p.detach().clone() for p in runner.model.parameters()],
                "popart_mu": runner.model.value_head.mu.clone(), "returns": returns,
                "updates": runner.update, "env_steps": runner.env_steps},
               Path(out_dir) / f"params{ctx.rank}.pt")
    shutdown(ctx)


if __name__ == "__main__":
    main(sys.argv[1])
