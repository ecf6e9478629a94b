"""PhysX's GPU library, which every physx_cuda env needs.

SAPIEN 3 ships without it: its `sapien.physx.enable_gpu()` downloads `libPhysXGpu_64.so` from the
network on first use into ~/.sapien/physx/<PhysX version>/ (no package registry carries it), with
no time limit, then loads it. On a machine without that network access the first physx_cuda env
would hang or fail deep inside ManiSkill. `require_physx_gpu()` enables it up front: where the
library is missing, SAPIEN's own download runs in a child process that is stopped after
`timeout_s` (name lookup and a stalled transfer included), and a failure is one error that names
the file and the ways out."""
from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path
from typing import Optional

LIBRARY_NAME = "libPhysXGpu_64.so"
# The child that fetches the library (SAPIEN's download, then its loading check).
FETCH_COMMAND = (sys.executable, "-c", "import sapien.physx; sapien.physx.enable_gpu()")


class PhysxGpuUnavailable(RuntimeError):
    """physx_cuda cannot run: PhysX's GPU library is missing and could not be fetched or loaded."""


def library_dir() -> Path:
    """Where SAPIEN looks for (and downloads) the library: ~/.sapien/physx/<PhysX version>/."""
    import sapien.physx

    return Path.home() / ".sapien" / "physx" / sapien.physx.version()


def _unavailable(path: Path, what: str) -> PhysxGpuUnavailable:
    return PhysxGpuUnavailable(
        f"physx_cuda needs PhysX's GPU library {path}, which {what}. On a machine with network access, "
        f"`python -c 'import sapien.physx; sapien.physx.enable_gpu()'` fetches it into {path.parent}; "
        f"copy {LIBRARY_NAME} there, or use sim=cpu (physx_cpu)")


def _fetch(path: Path, timeout_s: float) -> None:
    """SAPIEN's first-use download, in a child stopped after timeout_s; raises unless it left the
    library in place."""
    try:
        done = subprocess.run(list(FETCH_COMMAND), capture_output=True, text=True, timeout=timeout_s)
        why = (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]
    except subprocess.TimeoutExpired:
        why = f"no answer within {timeout_s:g} s"
    if not path.exists():
        raise _unavailable(path, f"is missing, and SAPIEN's download of it on first use failed ({why})")


def require_physx_gpu(timeout_s: float = 60.0) -> None:
    """Enable SAPIEN's GPU physics (a no-op once enabled), fetching the library where it is missing;
    PhysxGpuUnavailable where it cannot be had or does not load."""
    import sapien.physx

    if sapien.physx.is_gpu_enabled():
        return
    path = library_dir() / LIBRARY_NAME
    if not path.exists():
        _fetch(path, timeout_s)
    try:
        sapien.physx.enable_gpu()  # the library is in place: this only loads it
    except Exception as exc:  # a broken library, or no CUDA driver to load it with
        raise _unavailable(path, f"could not be loaded ({type(exc).__name__}: {exc})") from None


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
