"""Skip marks of the GPU tests: physx_cuda needs CUDA and PhysX's GPU library (tasks/physx_gpu.py),
which SAPIEN fetches from the network on first use; a skip says which one is missing."""
import pytest
import torch

from tasks.physx_gpu import physx_gpu_unavailable_reason

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
_physx_reason = physx_gpu_unavailable_reason()
needs_physx_gpu = pytest.mark.skipif(_physx_reason is not None, reason=_physx_reason or "")
