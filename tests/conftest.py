"""Suite-wide fixtures."""
import pytest


@pytest.fixture(scope="session")
def physx_gpu():
    """Skips a test unless physx_cuda can run here: CUDA, and PhysX's GPU library, which SAPIEN
    fetches from the network on first use (tasks/physx_gpu.py); the skip names what is missing.
    Session-scoped, so it is asked before any module fixture builds a GPU env, and only when such a
    test runs."""
    from tasks.physx_gpu import physx_gpu_unavailable_reason

    reason = physx_gpu_unavailable_reason()
    if reason is not None:
        pytest.skip(reason)
