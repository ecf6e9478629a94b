"""Marks shared by the suite's GPU tests."""
import pytest

# A test that runs physx_cuda: marked `gpu` and `physx_cuda` (so `-m "gpu and not physx_cuda"`
# selects the tests that need CUDA alone), and skipped through the `physx_gpu` fixture
# (tests/conftest.py) unless CUDA and PhysX's GPU library are both there.
PHYSX_CUDA = [pytest.mark.gpu, pytest.mark.physx_cuda, pytest.mark.usefixtures("physx_gpu")]


def needs_physx_cuda(test):
    """The PHYSX_CUDA marks on one test function."""
    for mark in PHYSX_CUDA:
        test = mark(test)
    return test
