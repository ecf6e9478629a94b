"""Env steps per second of the kinematic twin (tasks/kinematic/) against physx_cpu.

    python scripts/twin_speed.py [steps=200] [device=cpu] [batches=[64,256]] [obs_modes=[state]] [camera_size=64]

Times `step` of make_multitask_env(["FetchRearrange-v0"], B, sim_backend="kinematic") at B = 64 and
256 (auto-reset and episode statistics included) in each of obs_modes (state, depth: the head camera
ray-cast at camera_size) with uniform random actions, and a single
FetchRearrange-v0 physx_cpu env (gym.make, num_envs=1) for the same number of steps. Prints one line
per setup: env steps / s (B x steps / wall time)."""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from auxdistill.cli import UsageError, parse_command  # noqa: E402


def time_twin(B: int, steps: int, device: str, obs_mode: str = "state", camera_size: int = 64) -> float:
    from tasks.multitask import make_multitask_env

    env = make_multitask_env(["FetchRearrange-v0"], B, sim_backend="kinematic", device=device, seed=0,
                             obs_mode=obs_mode, camera_size=camera_size)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    acts = [(torch.rand(B, 10, generator=gen) * 2 - 1).to(device) for _ in range(steps)]
    for a in acts[:10]:  # warm-up
        env.step(a)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for a in acts:
        env.step(a)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return B * steps / (time.perf_counter() - t0)


def time_physx(steps: int) -> float:
    import tasks.world_envs  # noqa: F401

    env = gym.make("FetchRearrange-v0", num_envs=1, sim_backend="physx_cpu", obs_mode="state", force_threshold=None)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, 10)).astype(np.float32)
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if bool(term[0]) or bool(trunc[0]):
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


@dataclass
class SpeedOptions:
    steps: int = 200  # timed steps per setup
    device: str = "cpu"  # the twin's torch device
    batches: List[int] = field(default_factory=lambda: [64, 256])  # the twin's batch sizes
    obs_modes: List[str] = field(default_factory=lambda: ["state"])  # the twin's observation modes (state, depth)
    camera_size: int = 64  # depth image side with obs_modes depth


def check_options(args: SpeedOptions) -> None:
    if args.steps < 1 or not args.batches or min(args.batches) < 1:
        raise UsageError(f"steps={args.steps} and every batch of {args.batches} must be >= 1")


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_command(SpeedOptions, argv, __doc__, "scripts/twin_speed.py", check=check_options)
    if isinstance(args, int):
        return args
    print(f"torch threads {torch.get_num_threads()}")
    for mode in args.obs_modes:
        what = mode if mode != "depth" else f"depth {args.camera_size}x{args.camera_size}"
        for B in args.batches:
            rate = time_twin(B, args.steps, args.device, mode, args.camera_size)
            print(f"kinematic twin B={B} {what} ({args.device}): {rate:,.0f} env steps/s")
    print(f"physx_cpu FetchRearrange-v0 num_envs=1: {time_physx(args.steps):,.0f} env steps/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
