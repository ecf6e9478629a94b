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


# The platform the golden hashes (tests/trainer/test_golden.py, tests/tasks/test_world_golden.py) were
# recorded on. Bit-identical floats hold only for the same torch build and CPU vector ISA (torch's
# kernels, its sin/cos among them, round differently on AVX2 and AVX512), so elsewhere those tests
# skip, naming both platforms, instead of failing on rounding.
GOLDEN_PLATFORM = ("2.13.0+cpu", "AVX512")


def this_platform() -> tuple:
    import torch

    return torch.__version__, torch.backends.cpu.get_cpu_capability()


def skip_unless_golden_platform() -> None:
    import pytest

    if this_platform() != GOLDEN_PLATFORM:
        pytest.skip(f"golden hashes recorded on torch {GOLDEN_PLATFORM[0]} / {GOLDEN_PLATFORM[1]}, this machine "
                    f"is {this_platform()[0]} / {this_platform()[1]}: record them here to compare")
