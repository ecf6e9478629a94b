"""PhysX's GPU library, which every physx_cuda env needs.

SAPIEN 3 ships without it: its `sapien.physx.enable_gpu()` downloads `libPhysXGpu_64.so` from the
network on first use into ~/.sapien/physx/<PhysX version>/ (no package registry carries it), with
no timeout, then loads it. On a machine without that network access the first physx_cuda env
would hang or fail deep inside ManiSkill. `require_physx_gpu()` does the same enabling up front,
with a time limit, and turns a failure into one error that names the file and the ways out."""
from __future__ import annotations

import functools
import socket
from pathlib import Path
from typing import Optional

LIBRARY_NAME = "libPhysXGpu_64.so"


class PhysxGpuUnavailable(RuntimeError):
    """physx_cuda cannot run: PhysX's GPU library is missing and could not be fetched or loaded."""


def library_dir() -> Path:
    """Where SAPIEN looks for (and downloads) the library: ~/.sapien/physx/<PhysX version>/."""
    import sapien.physx

    return Path.home() / ".sapien" / "physx" / sapien.physx.version()


def require_physx_gpu(timeout_s: float = 60.0) -> None:
    """Enable SAPIEN's GPU physics (a no-op once enabled), fetching the library where it is missing
    with network operations limited to `timeout_s` seconds each; PhysxGpuUnavailable otherwise."""
    import sapien.physx

    if sapien.physx.is_gpu_enabled():
        return
    path = library_dir() / LIBRARY_NAME
    had_library = path.exists()
    old = socket.getdefaulttimeout()
    socket.setdefaulttimeout(timeout_s)  # SAPIEN's download passes no timeout of its own
    try:
        sapien.physx.enable_gpu()
    except Exception as exc:  # a download error, a bad zip, or a library or driver that does not load
        what = "could not be loaded" if had_library else \
            "is missing and SAPIEN's download of it on first use failed"
        raise PhysxGpuUnavailable(
            f"physx_cuda needs PhysX's GPU library {path}, which {what} ({type(exc).__name__}: {exc}). "
            f"On a machine with network access, `python -c 'import sapien.physx; sapien.physx.enable_gpu()'` "
            f"fetches it into {path.parent}; copy {LIBRARY_NAME} there, or use sim=cpu (physx_cpu)") from None
    finally:
        socket.setdefaulttimeout(old)


@functools.lru_cache(maxsize=None)
def physx_gpu_unavailable_reason() -> Optional[str]:
    """None where physx_cuda can run (CUDA, and the library enabled), else why not (for skips)."""
    import torch

    if not torch.cuda.is_available():
        return "needs CUDA"
    try:
        require_physx_gpu()
    except PhysxGpuUnavailable as exc:
        return str(exc)
    return None
