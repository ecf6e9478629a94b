"""Run under torchrun: the real Runner on the toy env, data parallel over gloo, all ranks in one
run directory OUT_DIR/<name>. mode "full" trains 4 updates; "crash" stops every rank after update
2 (checkpoints are written every update); "resume" continues run directory OUT_DIR/<name> (default
"interrupted") to update 4. Each rank saves its final parameters and episode windows to
OUT_DIR/<mode>[<name>]<k>.pt."""
import sys
from pathlib import Path

import torch

from auxdistill.distributed import init_from_environment, shutdown
from auxdistill.train import build_runner
from toy_run import toy_run_config


class Stop(Exception):
    pass


def stop_after_two(update: int) -> None:
    if update == 2:
        raise Stop


def main(out_dir: str, mode: str, name: str = "interrupted") -> None:
    ctx = init_from_environment("gloo")
    typed = toy_run_config("scale.checkpoint_every=1")
    run_dir = Path(out_dir) / ("full" if mode == "full" else name)
    runner = build_runner(typed, run_dir, {}, with_eval=False, resume="never" if mode != "resume" else "auto",
                          dist=ctx, on_update=stop_after_two if mode == "crash" else None)
    truncate = runner.metrics.truncate_after

    def logged_truncate(update: int) -> None:  # which ranks rewrite the shared metrics log
        (Path(out_dir) / f"truncated{name}{ctx.rank}").touch()
        truncate(update)

    runner.metrics.truncate_after = logged_truncate
    try:
        runner.run()
    except Stop:
        pass
    torch.save({"params": [p.detach().clone() for p in runner.model.parameters()],
                "windows": {n: {k: list(d) for k, d in w.items()} for n, w in runner.windows.items()},
                "update": runner.update}, Path(out_dir) / f"{mode}{name if mode == 'resume' else ''}{ctx.rank}.pt")
    shutdown(ctx)


if __name__ == "__main__":
    main(*sys.argv[1:])
