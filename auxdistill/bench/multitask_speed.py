"""Benchmark (not a test): steps/s of the batched multi-task env beside ManiSkill's stock
PickCube-v1 stepped in a single process, measured in the same run, and their ratio.

    python -m auxdistill.bench.multitask_speed                      # main + 5 aux x 2, state, CPU
    python -m auxdistill.bench.multitask_speed --tasks PickCube-v1 PickCube-v1 ... \\
        --envs-per-task 4 --num-workers 2
    python -m auxdistill.bench.multitask_speed --sim-backend physx_cuda --envs-per-task 171 \\
        --obs-mode depth --camera-size 128                          # GPU: 6 x 171 = 1,026 sub-scenes

The default task list is the Rearrange main task and its five aux tasks (issue 4's benchmark);
where the world env is not registered it falls back to six copies of PickCube-v1 (six task ids,
the same env), whose ratio is the pool's parallel speed-up minus its overhead.
"Steps" are sub-environment steps (a batched step of B slots counts B). Random actions in [-1, 1].
"""
from __future__ import annotations

import argparse
import time

WORLD_TASKS = ("FetchRearrange-v0", "FetchPick-v0", "FetchPlace-v0", "FetchOpenFridge-v0",
               "FetchOpenCabinet-v0", "FetchPickFromFridge-v0")


def single_process_steps_per_s(env_id: str, steps: int, warmup: int, obs_mode: str = "state") -> float:
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401
    import torch

    env = gym.make(env_id, num_envs=1, sim_backend="physx_cpu", obs_mode=obs_mode)
    try:
        env.reset(seed=0)
        space = env.action_space
        gen = torch.Generator().manual_seed(0)

        def run(n):
            for _ in range(n):
                a = torch.rand(space.shape, generator=gen) * 2 - 1
                _, _, term, trunc, _ = env.step(a)
                if bool(term.any()) or bool(trunc.any()):
                    env.reset()

        run(warmup)
        t0 = time.perf_counter()
        run(steps)
        return steps / (time.perf_counter() - t0)
    finally:
        env.close()


def multitask_steps_per_s(tasks: list[str], envs_per_task: int, num_workers: int, steps: int, warmup: int,
                          obs_mode: str, camera_size: int, sim_backend: str) -> tuple[float, float, int]:
    import torch

    from tasks.multitask import make_multitask_env

    t0 = time.perf_counter()
    env = make_multitask_env(tasks, envs_per_task, num_workers=num_workers, obs_mode=obs_mode,
                             camera_size=camera_size, sim_backend=sim_backend, seed=0)
    startup = time.perf_counter() - t0
    try:
        env.reset(seed=0)
        gen = torch.Generator().manual_seed(0)

        def run(n):
            for _ in range(n):
                a = (torch.rand(env.num_envs, 10, generator=gen) * 2 - 1).to(env.device)
                env.step(a)
            if env.device.type == "cuda":
                torch.cuda.synchronize()

        run(warmup)
        t0 = time.perf_counter()
        run(steps)
        return steps * env.num_envs / (time.perf_counter() - t0), startup, env.num_envs
    finally:
        env.close()


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=None, help="env ids (default: see the module docstring)")
    p.add_argument("--envs-per-task", type=int, default=2)
    p.add_argument("--num-workers", type=int, default=2)
    p.add_argument("--steps", type=int, default=200, help="batched steps timed for the multi-task env")
    p.add_argument("--baseline-steps", type=int, default=1000, help="steps timed for PickCube-v1")
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--obs-mode", default="state")
    p.add_argument("--camera-size", type=int, default=64)
    p.add_argument("--sim-backend", default="physx_cpu", choices=["physx_cpu", "physx_cuda"])
    args = p.parse_args(argv)
    if args.tasks is None:
        import gymnasium as gym

        from tasks.multitask import _import_registrations

        _import_registrations()
        world = list(WORLD_TASKS)
        args.tasks = world if all(t in gym.registry for t in world) else ["PickCube-v1"] * 6

    base = single_process_steps_per_s("PickCube-v1", args.baseline_steps, args.warmup)
    print(f"PickCube-v1 single process (physx_cpu, state): {base:.1f} steps/s")
    sps, startup, n = multitask_steps_per_s(args.tasks, args.envs_per_task, args.num_workers, args.steps,
                                            args.warmup, args.obs_mode, args.camera_size, args.sim_backend)
    workers = f"{args.num_workers} workers" if args.sim_backend == "physx_cpu" else "one batch"
    print(f"tasks: {' '.join(args.tasks)}")
    print(f"multi-task env: {len(args.tasks)} tasks x {args.envs_per_task} = {n} sub-envs, {args.sim_backend}, "
          f"{workers}, obs={args.obs_mode}: {sps:.1f} steps/s (startup {startup:.1f} s)")
    print(f"ratio multi-task / PickCube-v1 single process: {sps / base:.2f}")


if __name__ == "__main__":
    main()
