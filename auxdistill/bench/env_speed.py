"""Steps per second of FetchRearrange-v0 on physx_cpu beside ManiSkill's PickCube-v1 in the same run.

    python -m auxdistill.bench.env_speed [steps=1000] [depth=true] [camera_size=64]

Prints one line per env and the ratios (state: FetchRearrange / PickCube; depth: likewise with a
depth camera on both). Random actions; episodes reset when they end. Not a test.
"""
from __future__ import annotations

import sys
import time

import numpy as np


def _rate(env_id, steps, **kw):
    import gymnasium as gym

    env = gym.make(env_id, num_envs=1, sim_backend="physx_cpu", **kw)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape
    lo, hi = env.action_space.low, env.action_space.high
    acts = rng.uniform(lo, hi, size=(steps,) + shape).astype(np.float32)
    for a in acts[:20]:  # warm-up
        env.step(a)
    t = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if bool(np.asarray(term).any()) or bool(np.asarray(trunc).any()):
            env.reset()
    dt = time.perf_counter() - t
    env.close()
    return steps / dt


def main(argv=None) -> int:
    args = dict(steps="1000", depth="false", camera_size="64")
    for a in (sys.argv[1:] if argv is None else argv):
        k, _, v = a.partition("=")
        if k not in args:
            raise SystemExit(f"env_speed: unknown argument {k!r}; known {sorted(args)}")
        args[k] = v
    steps = int(args["steps"])
    import mani_skill.envs  # noqa: F401
    import tasks.envs  # noqa: F401

    pc = _rate("PickCube-v1", steps, obs_mode="state")
    fr = _rate("FetchRearrange-v0", steps, obs_mode="state")
    print(f"PickCube-v1 state: {pc:.1f} steps/s")
    print(f"FetchRearrange-v0 state: {fr:.1f} steps/s")
    print(f"ratio_state={fr / pc:.3f}")
    if args["depth"].lower() in ("true", "1"):
        n = max(steps // 10, 20)
        cs = int(args["camera_size"])
        pcd = _rate("PickCube-v1", n, obs_mode="depth", sensor_configs=dict(width=cs, height=cs))
        frd = _rate("FetchRearrange-v0", n, obs_mode="depth", camera_size=cs)
        print(f"PickCube-v1 depth {cs}x{cs}: {pcd:.1f} steps/s")
        print(f"FetchRearrange-v0 depth {cs}x{cs}: {frd:.1f} steps/s")
        print(f"ratio_depth={frd / pcd:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
