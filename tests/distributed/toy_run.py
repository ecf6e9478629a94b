"""The config the data-parallel workers share: the real conf/ composed onto the toy env, 4 updates
of 2 ranks x 12 envs x 16 steps, no evaluation. The workers run as torchrun scripts (their own
folder on sys.path), so this makes the repository root importable for tests.trainer.conftest."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.trainer.conftest import typed_cfg  # noqa: E402

TOY_RUN = ["scale=smoke", "sim.toy_env=true", "ppo.rollout_steps=16", "scale.total_steps=1536",
           "scale.eval_every=0", "record_rerun=false", "progress_bar=false"]


def toy_run_config(*extra: str):
    """The validated, typed TrainConfig of TOY_RUN plus `extra` overrides."""
    return typed_cfg(TOY_RUN + list(extra))
