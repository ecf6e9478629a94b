"""Run under torchrun: the real Runner on the toy env, data parallel over gloo. Rank k trains in
OUT_DIR/rank<k> (so the test can check that only rank 0 writes files) and saves its final
parameters and local episode returns to OUT_DIR/params<k>.pt."""
import sys
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from auxdistill.config import validate
from auxdistill.config.store import CONF_DIR
from auxdistill.distributed import init_from_environment, shutdown
from auxdistill.train import build_runner


def main(out_dir: str) -> None:
    ctx = init_from_environment("gloo")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            "scale=smoke", "sim.toy_env=true", "ppo.rollout_steps=16", "scale.total_steps=1536",
            "scale.eval_every=0", "record_rerun=false", "progress_bar=false"])
    validate(cfg)
    typed = OmegaConf.to_object(cfg)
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
