"""physx_cuda's PhysX GPU library (tasks/physx_gpu.py): SAPIEN's first-use download runs under a
time limit, and a failure is one error naming the library; the multi-task env checks it before
building a ManiSkill batch. SAPIEN is faked here (no GPU, no network)."""
from __future__ import annotations

import socket

import pytest
import sapien.physx

import tasks.physx_gpu as PG
from tasks.multitask import make_multitask_env
from tasks.testing import TEST_ENV_ID


@pytest.fixture
def sapien_without_gpu(monkeypatch):
    """SAPIEN whose enable_gpu() fails as its download does offline; records the socket timeout
    in force during the call."""
    seen = {}

    def enable_gpu():
        seen["timeout"] = socket.getdefaulttimeout()
        raise ConnectionError("Failed to resolve the download host")

    monkeypatch.setattr(sapien.physx, "is_gpu_enabled", lambda: False)
    monkeypatch.setattr(sapien.physx, "enable_gpu", enable_gpu)
    return seen


def test_a_failed_download_is_one_error_naming_the_library(sapien_without_gpu):
    before = socket.getdefaulttimeout()
    with pytest.raises(PG.PhysxGpuUnavailable) as err:
        PG.require_physx_gpu(timeout_s=7.0)
    msg = str(err.value)
    assert str(PG.library_dir() / PG.LIBRARY_NAME) in msg and "sim=cpu" in msg and "ConnectionError" in msg
    assert sapien_without_gpu["timeout"] == 7.0  # the download ran under the limit
    assert socket.getdefaulttimeout() == before  # and the process default is restored


def test_an_enabled_gpu_needs_nothing(monkeypatch):
    calls = []
    monkeypatch.setattr(sapien.physx, "is_gpu_enabled", lambda: True)
    monkeypatch.setattr(sapien.physx, "enable_gpu", lambda: calls.append(1))
    PG.require_physx_gpu()
    assert calls == []


def test_the_multitask_env_checks_before_building_a_maniskill_batch(sapien_without_gpu):
    with pytest.raises(PG.PhysxGpuUnavailable):
        make_multitask_env(["PickCube-v1"], 2, sim_backend="physx_cuda")
    # an env that does not simulate with SAPIEN (the CPU test env) needs no GPU physics
    env = make_multitask_env([TEST_ENV_ID], 2, sim_backend="physx_cuda")
    env.close()
    assert "timeout" in sapien_without_gpu  # asked once, for PickCube-v1 only
