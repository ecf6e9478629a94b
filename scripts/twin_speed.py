"""Env steps per second of the kinematic twin (tasks/kinematic/) against physx_cpu.

    PYTHONPATH=$PWD python scripts/twin_speed.py [--steps 200] [--device cpu]

Times `step` of make_multitask_env(["FetchRearrange-v0"], B, sim_backend="kinematic") at B = 64 and
256 (auto-reset and episode statistics included) with uniform random actions, and a single
FetchRearrange-v0 physx_cpu env (gym.make, num_envs=1) for the same number of steps. Prints one line
per setup: env steps / s (B x steps / wall time)."""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch


def time_twin(B: int, steps: int, device: str) -> float:
    from tasks.multitask import make_multitask_env

    env = make_multitask_env(["FetchRearrange-v0"], B, sim_backend="kinematic", device=device, seed=0)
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    print(f"torch threads {torch.get_num_threads()}")
    for B in (64, 256):
        print(f"kinematic twin B={B} ({args.device}): {time_twin(B, args.steps, args.device):,.0f} env steps/s")
    print(f"physx_cpu FetchRearrange-v0 num_envs=1: {time_physx(args.steps):,.0f} env steps/s")


if __name__ == "__main__":
    main()
