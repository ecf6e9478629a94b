"""physx_cuda's PhysX GPU library (tasks/physx_gpu.py): SAPIEN's first-use download runs in a child
that is stopped after the time limit, a failure is one error naming the library, and the
multi-task env checks before building a ManiSkill batch. SAPIEN's in-process calls and the fetching
child are faked (no GPU, no network here)."""
from __future__ import annotations

import sys
import time

import pytest
import sapien.physx

import tasks.multitask as MT
import tasks.physx_gpu as PG
from tasks.testing import TEST_ENV_ID


@pytest.fixture
def no_library(monkeypatch, tmp_path):
    """GPU physics off, the library's folder empty; returns the in-process enable_gpu() calls."""
    calls = []
    monkeypatch.setattr(PG, "library_dir", lambda: tmp_path)
    monkeypatch.setattr(sapien.physx, "is_gpu_enabled", lambda: False)
    monkeypatch.setattr(sapien.physx, "enable_gpu", lambda: calls.append(1))
    return calls


def _child(monkeypatch, code: str) -> None:
    monkeypatch.setattr(PG, "FETCH_COMMAND", (sys.executable, "-c", code))


def test_a_stalled_download_is_stopped_at_the_limit(monkeypatch, no_library, tmp_path):
    _child(monkeypatch, "import time; time.sleep(60)")
    start = time.monotonic()
    with pytest.raises(PG.PhysxGpuUnavailable) as err:
        PG.require_physx_gpu(timeout_s=1.0)
    assert time.monotonic() - start < 15
    msg = str(err.value)
    assert str(tmp_path / PG.LIBRARY_NAME) in msg and "no answer within 1 s" in msg and "sim=cpu" in msg
    assert no_library == []  # SAPIEN's own (unbounded) download never ran in this process


def test_a_failed_download_names_its_cause(monkeypatch, no_library):
    _child(monkeypatch, "raise SystemExit('Failed to resolve the download host')")
    with pytest.raises(PG.PhysxGpuUnavailable, match="Failed to resolve the download host"):
        PG.require_physx_gpu(timeout_s=30.0)


def test_a_fetched_library_is_then_loaded_in_process(monkeypatch, no_library, tmp_path):
    _child(monkeypatch, f"open({str(tmp_path / PG.LIBRARY_NAME)!r}, 'w').close()")
    PG.require_physx_gpu(timeout_s=30.0)
    assert no_library == [1]


def test_a_library_that_does_not_load_is_one_error(monkeypatch, no_library, tmp_path):
    (tmp_path / PG.LIBRARY_NAME).touch()
    _child(monkeypatch, "raise SystemExit('the child must not run: the library is there')")

    def broken():
        raise OSError("libcuda.so: cannot open shared object file")
    monkeypatch.setattr(sapien.physx, "enable_gpu", broken)
    with pytest.raises(PG.PhysxGpuUnavailable, match="could not be loaded .*libcuda"):
        PG.require_physx_gpu()


def test_an_enabled_gpu_needs_nothing(monkeypatch):
    monkeypatch.setattr(sapien.physx, "is_gpu_enabled", lambda: True)
    monkeypatch.setattr(sapien.physx, "enable_gpu", lambda: pytest.fail("enabled twice"))
    monkeypatch.setattr(PG, "FETCH_COMMAND", ("false",))
    PG.require_physx_gpu()


def test_the_multitask_env_checks_before_building_a_maniskill_batch(monkeypatch):
    asked = []

    def unavailable():
        asked.append(1)
        raise PG.PhysxGpuUnavailable("no library")
    monkeypatch.setattr(MT, "require_physx_gpu", unavailable)
    with pytest.raises(PG.PhysxGpuUnavailable):
        MT.make_multitask_env(["PickCube-v1"], 2, sim_backend="physx_cuda")
    # an env that does not simulate with SAPIEN (the CPU test env) needs no GPU physics
    MT.make_multitask_env([TEST_ENV_ID], 2, sim_backend="physx_cuda").close()
    assert asked == [1]


def test_the_gpu_tests_skip_naming_what_is_missing(monkeypatch, no_library):
    import torch

    _child(monkeypatch, "raise SystemExit('Failed to resolve the download host')")
    reason = PG.physx_gpu_unavailable_reason.__wrapped__  # uncached
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert reason() == "needs CUDA"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert PG.LIBRARY_NAME in reason() and "Failed to resolve" in reason()
