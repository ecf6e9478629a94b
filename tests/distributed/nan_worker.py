"""Run under torchrun: the real Runner on the toy env, data parallel over gloo, where only rank 1's
rewards turn NaN (from its 20th env step on). Every rank must stop with NonFiniteLossError rather
than wait forever in an all-reduce; each writes the message it stopped with to OUT_DIR/stop<k>.txt."""
import sys
from pathlib import Path

import torch

from auxdistill.algorithm import NonFiniteLossError
from auxdistill.distributed import init_from_environment, shutdown
from auxdistill.train import build_runner
from toy_run import toy_run_config


class NaNRewardsAfter:
    def __init__(self, env, steps: int):
        self.env, self.steps = env, steps

    def step(self, action):
        obs, reward, term, trunc, info = self.env.step(action)
        self.steps -= 1
        return obs, reward if self.steps > 0 else torch.full_like(reward, float("nan")), term, trunc, info

    def __getattr__(self, name):
        return getattr(self.env, name)


def main(out_dir: str) -> None:
    ctx = init_from_environment("gloo")
    typed = toy_run_config()
    runner = build_runner(typed, Path(out_dir) / f"rank{ctx.rank}", {}, with_eval=False,
                          resume="never", dist=ctx)
    if ctx.rank == 1:
        build = runner.env_builder
        runner.env_builder = lambda layout, seed: NaNRewardsAfter(build(layout, seed), 20)
    message = "no stop"
    try:
        runner.run()
    except NonFiniteLossError as exc:
        message = f"update {runner.update}: {exc}"
    (Path(out_dir) / f"stop{ctx.rank}.txt").write_text(message)
    shutdown(ctx)


if __name__ == "__main__":
    main(sys.argv[1])
