"""Helpers for the trainer tests: compose real configs (conf/) onto the toy env, tiny runners."""
from __future__ import annotations

from pathlib import Path
from typing import List

import pytest
import torch
from omegaconf import OmegaConf

from auxdistill.config import validate
from auxdistill.config.schema import TrainConfig
from auxdistill.config.store import compose_config

# A tiny but complete run: toy twins of the real tasks, 8-step rollouts, small model.
TINY = [
    "sim.toy_env=true", "scale=smoke", "scale.envs_per_task=2", "ppo.rollout_steps=8",
    "scale.eval_episodes=2", "scale.eval_every=0", "scale.checkpoint_every=1",
    "policy.hidden_size=16", "policy.critic_hidden=16", "record_rerun=false",
    "progress_bar=false",
]


def compose_cfg(overrides: List[str]):
    return validate(compose_config(overrides))


def typed_cfg(overrides: List[str]) -> TrainConfig:
    return OmegaConf.to_object(compose_cfg(overrides))


def tiny_cfg(extra: List[str] = ()) -> TrainConfig:
    return typed_cfg(TINY + list(extra))


def pool_cfg(method_overrides=None) -> TrainConfig:
    """Two tasks of the world's deterministic test envs (tasks/testing.py) on the CPU worker pool:
    2 updates of 4 envs x 6 steps."""
    from auxdistill.config.schema import AuxTaskSpec
    from tasks import testing

    cfg = TrainConfig()
    cfg.task.name, cfg.task.env_id = "main", testing.TEST_ENV_ID
    cfg.aux.name = "test"
    cfg.aux.tasks = [AuxTaskSpec(name="aux_b", env_id=testing.TEST_ENV_B_ID)]
    cfg.sim.num_workers = 1
    cfg.scale.envs_per_task = 2
    cfg.scale.total_steps = 48
    cfg.scale.eval_episodes = 2
    cfg.scale.checkpoint_every = 1
    cfg.ppo.rollout_steps = 6
    cfg.policy.hidden_size = 8
    cfg.policy.critic_hidden = 8
    cfg.record_rerun = False
    for k, v in (method_overrides or {}).items():
        setattr(cfg.method, k, v)
    return cfg


def make_runner(cfg: TrainConfig, run_dir: Path, **kw):
    from auxdistill.train import build_runner

    kw.setdefault("progress_bar", False)
    return build_runner(cfg, Path(run_dir), OmegaConf.to_container(OmegaConf.structured(cfg)), **kw)


def params(model) -> dict:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def same_params(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.fixture(autouse=True)
def _few_threads():
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
