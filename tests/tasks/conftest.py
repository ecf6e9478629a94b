"""Shared fixtures for the world tests (CPU, physx_cpu). One state-mode eval env per module keeps
the suite fast; episodes come from the default cache (data/episodes/, regenerated when missing)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks import episodes as E

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def eval_episodes():
    return {e["id"]: e for e in E.load_episodes("eval")}


@pytest.fixture(scope="module")
def env():
    e = gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="eval", force_threshold=None)
    yield e
    e.close()


_RENDER_OK = None


def render_ok() -> bool:
    global _RENDER_OK
    if _RENDER_OK is None:
        r = subprocess.run([sys.executable, str(ROOT / "scripts" / "check_render.py")], capture_output=True)
        _RENDER_OK = r.returncode == 0
    return _RENDER_OK


@pytest.fixture
def needs_render():
    if not render_ok():
        pytest.skip("SAPIEN cannot render here (scripts/check_render.py failed)")
